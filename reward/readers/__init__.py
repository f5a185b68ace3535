"""Readers of layer identities: QR codes (zxing-cpp) and page numbers (PP-OCRv4 via rapidocr-onnxruntime).

``IdentityReader`` is what the service and the CLI use: given one or more frames and the identities the
registry expects, it answers one of them or unknown. The OCR models load on first use (about a second).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from reward.readers.base import Reading, Seen, unknown, vote
from reward.readers.page import PageReader, PageReaderConfig, Region
from reward.readers.qr import QrReader

__all__ = ["Candidate", "IdentityReader", "Reading", "Seen", "check_image", "unknown"]

MIN_SIDE_PX = 64
MAX_SIDE_PX = 4096


@dataclass(frozen=True)
class Candidate:
    """An identity the registry expects now, and how the layer shows it."""

    identity: str
    kind: str  # "page" or "qr"


def check_image(image: object) -> np.ndarray:
    """The image as (H, W, 3) uint8 BGR, or ValueError saying what is wrong with it."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"expected an image array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise ValueError(f"image dtype must be uint8, got {image.dtype}")
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3), got shape {tuple(image.shape)}")
    h, w = image.shape[:2]
    if min(h, w) < MIN_SIDE_PX or max(h, w) > MAX_SIDE_PX:
        raise ValueError(f"image of {w}x{h} px: each side must be within [{MIN_SIDE_PX}, {MAX_SIDE_PX}]")
    return np.ascontiguousarray(image)


class IdentityReader:
    """QR first (about 1 ms), page numbers next (tens of ms); several frames vote."""

    def __init__(
        self, threads: int = 2, page: PageReaderConfig | None = None, min_confidence: float = 0.97
    ) -> None:
        self.threads = threads
        self.page_cfg = page or PageReaderConfig(min_confidence=min_confidence)
        self.min_confidence = min_confidence
        self.qr = QrReader()
        self._page: PageReader | None = None
        self._load = threading.Lock()

    @property
    def page(self) -> PageReader:
        with self._load:
            if self._page is None:
                from reward.readers.ocr import OcrEngine

                self._page = PageReader(OcrEngine(threads=self.threads), self.page_cfg)
            return self._page

    def warm_up(self) -> None:
        """Load the OCR models now rather than on the first request."""
        self.page.read(np.full((96, 96, 3), 255, np.uint8), ["1"])

    def read(
        self,
        images: Sequence[np.ndarray],
        candidates: Sequence[Candidate],
        page_region: Region | None = None,
        qr_region: Region | None = None,
    ) -> Reading:
        """The identity shown (one of ``candidates``) or unknown; frames must all agree when they read."""
        t0 = time.perf_counter()
        if not candidates:
            return unknown("nothing expected")
        frames = [check_image(im) for im in images]
        if not frames:
            return unknown("no frame")
        readings = [self._one(f, candidates, page_region, qr_region) for f in frames]
        r = vote(readings, self.min_confidence)
        return Reading(r.identity, r.confidence, r.detail, r.seen, (time.perf_counter() - t0) * 1000.0)

    def _one(
        self,
        frame: np.ndarray,
        candidates: Sequence[Candidate],
        page_region: Region | None,
        qr_region: Region | None,
    ) -> Reading:
        qr = [c.identity for c in candidates if c.kind == "qr"]
        pages = [c.identity for c in candidates if c.kind == "page"]
        seen: list[Seen] = []
        if qr:
            r = self.qr.read(_crop(frame, qr_region), qr)
            if r.seen:
                return r  # a code was decoded: it decides, also when it says unknown (unexpected or several)
            seen += r.seen
        if pages:
            r = self.page.read(frame, pages, page_region)
            return Reading(r.identity, r.confidence, r.detail, (*seen, *r.seen), r.elapsed_ms)
        return unknown("no QR code decoded", seen)


def _crop(frame: np.ndarray, region: Region | None) -> np.ndarray:
    if region is None:
        return frame
    h, w = frame.shape[:2]
    x0, y0, x1, y1 = region
    return frame[
        int(y0 * h) : max(int(y1 * h), int(y0 * h) + 16), int(x0 * w) : max(int(x1 * w), int(x0 * w) + 16)
    ]
