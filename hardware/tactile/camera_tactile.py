"""Vision-based fingertip tactile sensor through OpenCV (paper S4): tiles -> mosaic -> flow -> 25x25x3.

The compound-eye sensor images its elastomer's random colour pattern through a microlens array, so the
raw frame holds a grid of small views. Processing, per frame:

1. cut the 15 tiles (config `tiles`, raw-image pixels) and stitch them row by row into one mosaic, turned
   and mirrored (`rot90`, `mirror`) so that its rows run along alpha and its columns along beta;
2. dense optical flow (DIS or Farneback) from the no-contact reference mosaic to this one, on locally
   contrast-normalised images so that brightness changes under load do not bias the flow;
3. channels 0 and 1: the flow along rows (alpha) and columns (beta), area-resampled to 25x25 and scaled
   to mm by span_mm; channel 2 (config `third_channel`): the relative brightness change after motion
   compensation, the flow's divergence, or its magnitude, times gamma_gain (mm), or zero.

The reference is the average of `reference_frames` frames taken at start (fingers open) and is replaced by
the newest frame whenever the finger is read while deflated (refresh_when_open), so slow drift of the
illumination or the elastomer never accumulates. cv2.VideoCapture is used unless a capture is injected
(hardware.fakes.tactile.FakeTactileCamera in tests).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any, Protocol

import cv2
import numpy as np

from hardware.errors import HardwareError, InvalidReading, StaleData
from hardware.tactile.base import (
    FIELD_SHAPE,
    CameraTactileConfig,
    Finger,
    TactileCameraSpec,
    TactileFrame,
    condition,
)

log = logging.getLogger(__name__)

MAX_MOSAIC_PX = 160
"""Longer side of the mosaic when tile_size is not given."""
NORM_SIGMA_PX = 8.0
"""Scale of the local contrast normalisation before flow (larger than the pattern, smaller than the load)."""


class Capture(Protocol):
    """The part of cv2.VideoCapture this driver uses."""

    def isOpened(self) -> bool: ...

    def read(self) -> tuple[bool, Any]: ...

    def grab(self) -> bool: ...

    def set(self, prop: int, value: float) -> bool: ...

    def release(self) -> None: ...


def open_capture(source: int | str) -> Capture:
    """cv2.VideoCapture on a device index, device path, file or image-sequence pattern."""
    cap: Capture = cv2.VideoCapture(source)
    return cap


class TactilePipeline:
    """Pure image processing from raw frames to deformation fields; holds the reference mosaic."""

    def __init__(self, cfg: CameraTactileConfig, spec: TactileCameraSpec) -> None:
        self.cfg = cfg
        self.spec = spec
        _, _, w, h = cfg.tiles[0]
        rows, cols = cfg.grid
        if cfg.tile_size is not None:
            self.tile_size = cfg.tile_size
        else:
            shrink = min(1.0, MAX_MOSAIC_PX / max(rows * h, cols * w))
            self.tile_size = (max(4, round(w * shrink)), max(4, round(h * shrink)))
        tw, th = self.tile_size
        mh, mw = rows * th, cols * tw
        if spec.rot90 % 2:
            mh, mw = mw, mh
        self.mosaic_shape = (mh, mw)
        self.mm_per_px = (cfg.span_mm[0] / mh, cfg.span_mm[1] / mw)
        """mm per mosaic pixel along rows (alpha) and columns (beta)."""
        self._reference: np.ndarray | None = None
        self._reference_norm: np.ndarray | None = None
        if cfg.flow == "dis":
            self._dis = cv2.DISOpticalFlow.create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
            self._dis.setFinestScale(0)
            self._dis.setVariationalRefinementIterations(10)

    # -------------------------------------------------------------- geometry

    def stitch(self, raw: np.ndarray) -> np.ndarray:
        """Grey float32 mosaic of the tiles, oriented so rows run along alpha and columns along beta."""
        img = np.asarray(raw)
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        if img.ndim != 2:
            raise InvalidReading(f"tactile frame has shape {np.asarray(raw).shape}")
        rows, cols = self.cfg.grid
        tw, th = self.tile_size
        mosaic = np.empty((rows * th, cols * tw), dtype=np.float32)
        for i, (x, y, w, h) in enumerate(self.cfg.tiles):
            tile = img[y : y + h, x : x + w]
            if tile.shape != (h, w):
                raise InvalidReading(f"tactile frame {img.shape} too small for tile {i} at {(x, y, w, h)}")
            if (w, h) != (tw, th):
                tile = cv2.resize(tile, (tw, th), interpolation=cv2.INTER_AREA)
            r, c = divmod(i, cols)
            mosaic[r * th : (r + 1) * th, c * tw : (c + 1) * tw] = tile
        return self.orient(mosaic)

    def orient(self, mosaic: np.ndarray) -> np.ndarray:
        out = np.rot90(mosaic, self.spec.rot90) if self.spec.rot90 else mosaic
        return np.ascontiguousarray(out[:, ::-1] if self.spec.mirror else out)

    # -------------------------------------------------------------- reference and flow

    @staticmethod
    def normalise(img: np.ndarray) -> np.ndarray:
        """Local zero-mean, unit-contrast image as uint8: brightness and contrast changes cancel."""
        mean = cv2.GaussianBlur(img, (0, 0), NORM_SIGMA_PX)
        d = img - mean
        std = np.sqrt(cv2.GaussianBlur(d * d, (0, 0), NORM_SIGMA_PX)) + 1e-3
        return np.clip(128.0 + 40.0 * d / std, 0, 255).astype(np.uint8)

    def set_reference(self, raws: list[np.ndarray]) -> None:
        mosaics = [self.stitch(r) for r in raws]
        self._reference = np.mean(mosaics, axis=0).astype(np.float32)
        self._reference_norm = self.normalise(self._reference)

    @property
    def has_reference(self) -> bool:
        return self._reference is not None

    def flow_px(self, mosaic: np.ndarray) -> np.ndarray:
        """Dense flow (H, W, 2) from the reference, channel 0 along rows (alpha), 1 along columns (beta)."""
        if self._reference_norm is None:
            raise HardwareError("tactile: no reference frame yet")
        cur = self.normalise(mosaic)
        empty = np.zeros((*cur.shape, 2), dtype=np.float32)
        if self.cfg.flow == "dis":
            f = self._dis.calc(self._reference_norm, cur, empty)
        else:
            f = cv2.calcOpticalFlowFarneback(self._reference_norm, cur, empty, 0.5, 3, 15, 5, 5, 1.1, 0)
        return np.ascontiguousarray(np.asarray(f)[..., ::-1])

    def field(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(25x25x3 deformation field in mm, oriented uint8 mosaic) of one raw frame."""
        mosaic = self.stitch(raw)
        flow = self.flow_px(mosaic)
        n = FIELD_SHAPE[0]
        small = cv2.resize(flow, (n, n), interpolation=cv2.INTER_AREA)
        out = np.empty(FIELD_SHAPE, dtype=np.float32)
        out[..., 0] = small[..., 0] * self.mm_per_px[0]
        out[..., 1] = small[..., 1] * self.mm_per_px[1]
        out[..., 2] = self._third(mosaic, flow, small)
        if not np.isfinite(out).all():
            raise InvalidReading("tactile: non-finite deformation field")
        return out, np.clip(mosaic, 0, 255).astype(np.uint8)

    def _third(self, mosaic: np.ndarray, flow: np.ndarray, small: np.ndarray) -> np.ndarray:
        mode, gain, n = self.cfg.third_channel, self.cfg.gamma_gain, FIELD_SHAPE[0]
        if mode == "zero":
            return np.zeros((n, n), dtype=np.float32)
        if mode == "magnitude":
            mm = np.hypot(small[..., 0] * self.mm_per_px[0], small[..., 1] * self.mm_per_px[1])
            return (mm * gain).astype(np.float32)
        sigma = self.cfg.blur_sigma_px

        def blur(a: np.ndarray) -> np.ndarray:
            return cv2.GaussianBlur(a, (0, 0), sigma) if sigma > 0 else a

        if mode == "divergence":
            div = np.gradient(blur(flow[..., 0]), axis=0) + np.gradient(blur(flow[..., 1]), axis=1)
            return cv2.resize(div * gain, (n, n), interpolation=cv2.INTER_AREA).astype(np.float32)
        # intensity: bring the current mosaic back onto the reference grid, then compare brightness
        assert self._reference is not None
        h, w = mosaic.shape
        gy, gx = np.mgrid[0:h, 0:w].astype(np.float32)
        sx, sy = gx + flow[..., 1], gy + flow[..., 0]
        back = cv2.remap(mosaic, sx, sy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        # pixels whose material left the mosaic have no counterpart: leave them out of both averages
        valid = ((sx >= 0) & (sx <= w - 1) & (sy >= 0) & (sy <= h - 1)).astype(np.float32)
        ratio = blur(back * valid) / np.maximum(blur(self._reference * valid), 1.0) - 1.0
        return cv2.resize(ratio * gain, (n, n), interpolation=cv2.INTER_AREA).astype(np.float32)


class CameraTactile:
    """The Tactile Protocol on one fingertip camera."""

    def __init__(
        self,
        cfg: CameraTactileConfig,
        finger: Finger,
        capture: Capture | None = None,
        is_open: Callable[[], bool] | None = None,
    ) -> None:
        self.cfg = cfg
        self.finger: Finger = finger
        self.spec = cfg.index if finger == "index" else cfg.thumb
        self.pipeline = TactilePipeline(cfg, self.spec)
        self.is_open = is_open
        """Tells whether this finger is deflated now; set by the cell so the reference can refresh."""
        self.refreshes = 0
        self._cap: Capture = capture if capture is not None else open_capture(self.spec.source)
        if not self._cap.isOpened():
            raise HardwareError(f"tactile {finger}: cannot open camera {self.spec.source!r}")
        try:
            if cfg.frame_size is not None:
                self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, cfg.frame_size[0])
                self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, cfg.frame_size[1])
            self._cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
            self.pipeline.set_reference([self._grab() for _ in range(cfg.reference_frames)])
        except BaseException:
            self._cap.release()
            raise

    def _grab(self) -> np.ndarray:
        """One frame taken after this call (buffered frames are flushed first)."""
        t0 = time.monotonic()
        for _ in range(self.cfg.flush_frames):
            self._cap.grab()
        ok, frame = self._cap.read()
        if not ok or frame is None:
            raise StaleData(f"tactile {self.finger}: camera {self.spec.source!r} gave no frame")
        took = time.monotonic() - t0
        if took > self.cfg.max_age_s:
            raise StaleData(f"tactile {self.finger}: frame took {took:.3f} s (limit {self.cfg.max_age_s} s)")
        return np.asarray(frame)

    def refresh_reference(self) -> None:
        """Retake the no-contact reference now (the finger must be open)."""
        self.pipeline.set_reference([self._grab() for _ in range(self.cfg.reference_frames)])
        self.refreshes += 1

    def read(self) -> TactileFrame:
        raw = self._grab()
        stamp = time.monotonic()
        field, _ = self.pipeline.field(raw)
        if self.cfg.refresh_when_open and self.is_open is not None and self.is_open():
            self.pipeline.set_reference([raw])
            self.refreshes += 1
        return TactileFrame(raw, condition(field, self.cfg), stamp)

    def close(self) -> None:
        self._cap.release()
