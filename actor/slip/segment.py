"""Object segmentation for the slip module: a Segmenter Protocol, a classical default that needs no weights,
and a Segment Anything backend (the ``[sam]`` extra) that loads a local checkpoint on the CPU.

The classical segmenter fits the support plane to the depth image (RANSAC, preferring the farthest large
plane, so a stack whose top fills the view is not taken for the table), takes what stands above it, adds what
differs in colour from the plane's own pixels, and refines the union with GrabCut (OpenCV's graph cut) at
half resolution. It ends, like every backend, with the largest connected region with its holes filled (the
page number printed on a page is part of the page).
"""

from __future__ import annotations

import logging
import sys
import types
from pathlib import Path
from typing import Any, Literal, Protocol, runtime_checkable

import cv2
import numpy as np
from pydantic import Field

from hardware.camera.base import RGBDFrame
from shared.config import StrictModel

log = logging.getLogger(__name__)

GRABCUT_SEED = 0x5EED
"""Seed of GrabCut's k-means initialisation, so that a frame always gives the same mask."""


class SegmentationError(RuntimeError):
    """No object found in the frame."""


class SegmenterConfig(StrictModel):
    """Which segmenter the slip module uses, and its settings."""

    kind: Literal["classical", "sam"] = "classical"
    """classical: depth plane + colour + GrabCut, no weights; sam: Segment Anything from a local checkpoint."""
    min_area_px: int = Field(500, ge=1)
    """Smallest object mask accepted, pixels; anything smaller is 'no object in view'."""
    min_height_mm: float = Field(2.0, ge=0.0)
    """Height above the support plane from which a pixel counts as object by depth alone."""
    plane_tolerance_mm: float = Field(2.5, gt=0.0)
    """RANSAC inlier distance to the support plane."""
    grabcut_iters: int = Field(2, ge=0)
    """GrabCut iterations (0 skips the graph-cut refinement)."""
    sam_checkpoint: Path | None = None
    """Local Segment Anything checkpoint (.pth) for kind sam; never downloaded."""
    sam_model_type: Literal["vit_b", "vit_l", "vit_h"] = "vit_b"
    """Segment Anything architecture matching the checkpoint."""


@runtime_checkable
class Segmenter(Protocol):
    """Frame -> boolean (H, W) mask of the one object to slip on; raises SegmentationError when none."""

    def segment(self, frame: RGBDFrame) -> np.ndarray: ...


def clean_mask(mask: np.ndarray, min_area_px: int) -> np.ndarray:
    """Largest 8-connected region, holes filled; SegmentationError if none is big enough."""
    m = mask.astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n <= 1:
        raise SegmentationError("no object in view")
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[largest, cv2.CC_STAT_AREA] < min_area_px:
        raise SegmentationError(
            f"object in view is too small to slip on ({stats[largest, cv2.CC_STAT_AREA]} px)"
        )
    region = (labels == largest).astype(np.uint8)
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(region)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool)


def _points(frame: RGBDFrame, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points of a pixel grid with valid depth, and their (v, u) indices."""
    d = frame.depth[::stride, ::stride].astype(np.float64)
    vv, uu = np.mgrid[0 : frame.depth.shape[0] : stride, 0 : frame.depth.shape[1] : stride]
    ok = np.isfinite(d) & (d > 0)
    k = frame.intrinsics
    z = d[ok]
    pts = np.stack([(uu[ok] - k.cx) * z / k.fx, (vv[ok] - k.cy) * z / k.fy, z], axis=1)
    return pts, np.stack([vv[ok], uu[ok]], axis=1)


def _fit_plane(pts: np.ndarray, tol: float, rng: np.random.Generator, iters: int = 60) -> np.ndarray | None:
    """RANSAC + least squares: plane (n, d) with n . p + d = 0, n towards the camera (n_z < 0)."""
    if len(pts) < 3:
        return None
    best, best_count = None, 0
    for _ in range(iters):
        a, b, c = pts[rng.choice(len(pts), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue
        n /= norm
        count = int(np.count_nonzero(np.abs(pts @ n - n @ a) < tol))
        if count > best_count:
            best, best_count = np.append(n, -n @ a), count
    if best is None:
        return None
    inl = pts[np.abs(pts @ best[:3] + best[3]) < tol]
    centre = inl.mean(axis=0)
    _, _, vt = np.linalg.svd(inl - centre, full_matrices=False)
    n = vt[2] if vt[2][2] < 0 else -vt[2]
    return np.append(n, -n @ centre)


def support_plane(frame: RGBDFrame, tol_m: float, seed: int = 0) -> np.ndarray | None:
    """The farthest plane that holds at least 10% of the points (the table, not the stack's top)."""
    pts, _ = _points(frame, 8)
    rng = np.random.default_rng(seed)
    plane = _fit_plane(pts, tol_m, rng)
    for _ in range(2):
        if plane is None:
            return None
        height = pts @ plane[:3] + plane[3]  # > 0: towards the camera
        behind = pts[height < -2 * tol_m]
        if len(behind) < 0.1 * len(pts):
            return plane
        deeper = _fit_plane(behind, tol_m, rng)
        if deeper is None:
            return plane
        plane = deeper
    return plane


def height_map(frame: RGBDFrame, plane: np.ndarray) -> np.ndarray:
    """Height of every pixel above the plane, metres (NaN where depth is invalid)."""
    k = frame.intrinsics
    h, w = frame.depth.shape
    d = cv2.medianBlur(frame.depth.astype(np.float32), 5).astype(np.float64)
    d[~np.isfinite(d) | (d <= 0)] = np.nan
    uu = (np.arange(w) - k.cx) / k.fx
    vv = (np.arange(h) - k.cy) / k.fy
    return (plane[0] * uu[None, :] + plane[1] * vv[:, None] + plane[2]) * d + plane[3]


class ClassicalSegmenter:
    """Support plane on depth, colour contrast against it, GrabCut refinement; no learned weights."""

    def __init__(self, cfg: SegmenterConfig | None = None) -> None:
        self.cfg = cfg or SegmenterConfig()

    def segment(self, frame: RGBDFrame) -> np.ndarray:
        cfg = self.cfg
        plane = support_plane(frame, cfg.plane_tolerance_mm / 1000.0)
        colour = frame.color
        if plane is None:
            raise SegmentationError("no valid depth to find the support plane")
        height = height_map(frame, plane)
        by_depth = np.nan_to_num(height, nan=0.0) > cfg.min_height_mm / 1000.0
        on_plane = np.abs(np.nan_to_num(height, nan=1.0)) < cfg.plane_tolerance_mm / 1000.0
        plane_px = colour[on_plane & ~by_depth]
        if len(plane_px) < 100:
            plane_px = colour.reshape(-1, 3)
        ref = np.median(plane_px.reshape(-1, 3), axis=0)
        dist = np.linalg.norm(colour.astype(np.float32) - ref.astype(np.float32), axis=2)
        dist_u8 = np.clip(dist, 0, 255).astype(np.uint8)
        dist_u8 = cv2.GaussianBlur(dist_u8, (5, 5), 0)
        thr, _ = cv2.threshold(dist_u8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        by_colour = dist_u8 > max(thr, 25.0)  # below 25 grey levels the 'contrast' is the plane's texture
        seed = by_depth | by_colour
        if not seed.any():
            raise SegmentationError("nothing stands above or differs from the support plane")
        if cfg.grabcut_iters == 0:
            return clean_mask(seed, cfg.min_area_px)
        return clean_mask(self._grabcut(colour, by_depth, by_colour), cfg.min_area_px)

    def _grabcut(self, colour: np.ndarray, by_depth: np.ndarray, by_colour: np.ndarray) -> np.ndarray:
        h, w = by_depth.shape
        small = cv2.resize(colour, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        sd: np.ndarray = np.asarray(
            cv2.resize(by_depth.astype(np.uint8), (w // 2, h // 2), interpolation=cv2.INTER_NEAREST), np.uint8
        )
        sc: np.ndarray = np.asarray(
            cv2.resize(by_colour.astype(np.uint8), (w // 2, h // 2), interpolation=cv2.INTER_NEAREST),
            np.uint8,
        )
        kernel = np.ones((5, 5), np.uint8)
        both = cv2.erode(sd & sc, kernel) if (sd & sc).any() else cv2.erode(sd | sc, kernel)
        near = cv2.dilate(sd | sc, kernel, iterations=2)
        gc = np.full(sd.shape, cv2.GC_BGD, np.uint8)
        gc[near > 0] = cv2.GC_PR_BGD
        gc[(sd | sc) > 0] = cv2.GC_PR_FGD
        gc[both > 0] = cv2.GC_FGD
        if not (gc == cv2.GC_FGD).any() or not (gc == cv2.GC_BGD).any():
            return by_depth | by_colour  # GrabCut needs both labels; the seed is all we know
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        # GrabCut seeds its colour models' k-means from OpenCV's (thread-local) global RNG, which every call
        # advances: without a fixed seed the same frame gives a different mask on each call.
        cv2.setRNGSeed(GRABCUT_SEED)
        cv2.grabCut(small, gc, None, bgd, fgd, self.cfg.grabcut_iters, cv2.GC_INIT_WITH_MASK)  # type: ignore[call-overload]
        fg = ((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)).astype(np.uint8)
        return cv2.resize(fg, (w, h), interpolation=cv2.INTER_LINEAR) > 0


def _torchvision_shim() -> None:
    """segment-anything imports two torchvision helpers at import time, and torchvision cannot be installed
    next to torch 2.13: provide the PIL resize and the box ops it uses, unless torchvision is really there."""
    try:
        import torchvision  # noqa: F401

        return
    except ImportError:
        pass
    import torch
    from PIL import Image

    tv = types.ModuleType("torchvision")
    transforms = types.ModuleType("torchvision.transforms")
    functional = types.ModuleType("torchvision.transforms.functional")
    ops = types.ModuleType("torchvision.ops")
    boxes = types.ModuleType("torchvision.ops.boxes")

    def to_pil_image(a: np.ndarray) -> Image.Image:
        return Image.fromarray(np.asarray(a))

    def resize(img: Image.Image, size: tuple[int, int] | list[int]) -> Image.Image:
        h, w = size
        return img.resize((int(w), int(h)), Image.Resampling.BILINEAR)

    def box_area(b: torch.Tensor) -> torch.Tensor:
        return (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])

    def batched_nms(b: torch.Tensor, scores: torch.Tensor, idxs: torch.Tensor, iou: float) -> torch.Tensor:
        order = scores.argsort(descending=True)
        keep: list[int] = []
        for i in order.tolist():
            ok = True
            for j in keep:
                if idxs[i] != idxs[j]:
                    continue
                lt = torch.maximum(b[i, :2], b[j, :2])
                rb = torch.minimum(b[i, 2:], b[j, 2:])
                inter = (rb - lt).clamp(min=0).prod()
                union = box_area(b[i : i + 1])[0] + box_area(b[j : j + 1])[0] - inter
                if inter / union > iou:
                    ok = False
                    break
            if ok:
                keep.append(i)
        return torch.tensor(keep, dtype=torch.long)

    functional.to_pil_image = to_pil_image  # type: ignore[attr-defined]
    functional.resize = resize  # type: ignore[attr-defined]
    boxes.box_area = box_area  # type: ignore[attr-defined]
    boxes.batched_nms = batched_nms  # type: ignore[attr-defined]
    tv.transforms, transforms.functional = transforms, functional  # type: ignore[attr-defined]
    tv.ops, ops.boxes = ops, boxes  # type: ignore[attr-defined]
    sys.modules.update(
        {
            "torchvision": tv,
            "torchvision.transforms": transforms,
            "torchvision.transforms.functional": functional,
            "torchvision.ops": ops,
            "torchvision.ops.boxes": boxes,
        }
    )


class SamSegmenter:
    """Segment Anything on the CPU from a local checkpoint, prompted with the classical segmenter's box.

    The box prompt comes from the depth/colour seed (or the whole frame if it finds nothing); of SAM's three
    candidate masks the one with the best predicted IoU wins.
    """

    def __init__(self, cfg: SegmenterConfig, model: Any = None) -> None:
        """Load ``cfg.sam_checkpoint`` into the ``cfg.sam_model_type`` architecture, or use ``model`` (a built
        ``segment_anything.modeling.Sam``) as it is."""
        if model is None:
            if cfg.sam_checkpoint is None:
                raise ValueError(
                    "segmenter kind sam needs sam_checkpoint (a local .pth file; nothing is downloaded)"
                )
            if not cfg.sam_checkpoint.is_file():
                raise FileNotFoundError(f"Segment Anything checkpoint not found: {cfg.sam_checkpoint}")
        _torchvision_shim()
        try:
            from segment_anything import SamPredictor, sam_model_registry
        except ImportError as exc:
            raise ImportError("the sam segmenter needs the [sam] extra: pip install -e '.[sam]'") from exc
        self.cfg = cfg
        if model is None:
            import torch

            model = sam_model_registry[cfg.sam_model_type](checkpoint=None)
            state = torch.load(str(cfg.sam_checkpoint), map_location="cpu", weights_only=True)
            model.load_state_dict(state)
        self.predictor = SamPredictor(model.to("cpu").eval())
        self.prompt = ClassicalSegmenter(cfg.model_copy(update={"grabcut_iters": 0}))

    def segment(self, frame: RGBDFrame) -> np.ndarray:
        h, w = frame.depth.shape
        try:
            seed = self.prompt.segment(frame)
            vs, us = np.nonzero(seed)
            box = np.array([us.min(), vs.min(), us.max(), vs.max()], dtype=np.float32)
        except SegmentationError:
            box = np.array([0, 0, w - 1, h - 1], dtype=np.float32)
        self.predictor.set_image(cv2.cvtColor(frame.color, cv2.COLOR_BGR2RGB))
        masks, scores, _ = self.predictor.predict(box=box, multimask_output=True)
        return clean_mask(masks[int(np.argmax(scores))], self.cfg.min_area_px)


def make_segmenter(cfg: SegmenterConfig) -> Segmenter:
    if cfg.kind == "sam":
        return SamSegmenter(cfg)
    return ClassicalSegmenter(cfg)
