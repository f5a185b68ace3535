"""QR codes with zxing-cpp: a decoded payload is exact (Reed-Solomon checked), so the only questions are whether
it is one of the expected identities and whether the frame shows one identity or several.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from reward.readers.base import Reading, Seen, unknown


@dataclass(frozen=True)
class QrReaderConfig:
    """Which extra attempts a frame gets when the plain decode finds nothing."""

    retries: bool = True


class QrReader:
    """Decodes QR and Micro QR codes and keeps the ones the registry expects."""

    def __init__(self, cfg: QrReaderConfig | None = None) -> None:
        import zxingcpp

        self.cfg = cfg or QrReaderConfig()
        self._zx = zxingcpp
        self._formats = zxingcpp.barcode_formats_from_str("QRCode,MicroQRCode")

    def decode(self, image: np.ndarray) -> list[tuple[str, tuple[float, float]]]:
        """Every payload found, with its centre in frame pixels; tries harder views only when needed."""
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        found = self._read(gray)
        if found or not self.cfg.retries:
            return found
        # a code seen at a slant or blurred: find code-like patches, warp each square and decode it alone
        for quad, grow in code_quads(gray):
            side = 264
            dst = np.array([[0, 0], [side, 0], [side, side], [0, side]], np.float32)
            c = quad.mean(axis=0)
            src = (c + (quad - c) * grow).astype(np.float32)
            m = cv2.getPerspectiveTransform(src, dst)
            crop = cv2.warpPerspective(
                gray, m, (side, side), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE
            )
            views = (
                crop,
                cv2.adaptiveThreshold(crop, 255, cv2.ADAPTIVE_THRESH_GAUSSIAN_C, cv2.THRESH_BINARY, 31, 3),
                cv2.GaussianBlur(crop, (0, 0), 2.0),
            )
            for view in views:
                hits = self._read(view)
                if hits:
                    return [(text, (float(c[0]), float(c[1]))) for text, _ in hits]
        clahe = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(8, 8)).apply(gray)
        for img, scale in (
            (clahe, 1.0),
            (cv2.resize(gray, None, fx=2.0, fy=2.0, interpolation=cv2.INTER_CUBIC), 0.5),
            (_sharpen(cv2.resize(clahe, None, fx=2.0, fy=2.0, interpolation=cv2.INTER_CUBIC)), 0.5),
        ):
            found = self._read(img, scale)
            if found:
                return found
        return []

    def _read(self, img: np.ndarray, scale: float = 1.0) -> list[tuple[str, tuple[float, float]]]:
        out = []
        for r in self._zx.read_barcodes(img, formats=self._formats):
            if not r.valid:
                continue
            p = r.position
            pts = [p.top_left, p.top_right, p.bottom_right, p.bottom_left]
            cx = sum(q.x for q in pts) / 4.0 * scale
            cy = sum(q.y for q in pts) / 4.0 * scale
            out.append((str(r.text), (float(cx), float(cy))))
        return out

    def read(self, image: np.ndarray, candidates: Sequence[str]) -> Reading:
        t0 = time.perf_counter()
        expected = set(candidates)
        found = self.decode(image)
        ms = (time.perf_counter() - t0) * 1000.0
        if not found:
            return unknown("no QR code decoded", elapsed_ms=ms)
        seen = tuple(
            Seen(text, 1.0, where, text in expected, "" if text in expected else "not expected")
            for text, where in found
        )
        hits = sorted({s.text for s in seen if s.accepted})
        others = sorted({s.text for s in seen if not s.accepted})
        if len(hits) > 1:
            return unknown(f"several expected codes visible: {hits}", seen, ms)
        if hits and others:
            return unknown(f"an unexpected code is visible beside {hits[0]!r}: {others}", seen, ms)
        if not hits:
            return unknown(f"only unexpected codes visible: {others}", seen, ms)
        return Reading(hits[0], 1.0, "QR code decoded", seen, ms)


def _order(q: np.ndarray) -> np.ndarray:
    """Corners by angle about the centre: top-left, top-right, bottom-right, bottom-left (image y down)."""
    c = q.mean(axis=0)
    return q[np.argsort(np.arctan2(q[:, 1] - c[1], q[:, 0] - c[0]))].astype(np.float32)


def _quad(contour: np.ndarray) -> np.ndarray | None:
    hull = cv2.convexHull(contour)
    peri = cv2.arcLength(hull, True)
    for eps in (0.02, 0.04, 0.06, 0.08):
        ap = cv2.approxPolyDP(hull, eps * peri, True)
        if len(ap) == 4:
            return _order(ap.reshape(4, 2).astype(np.float32))
    return None


def code_quads(gray: np.ndarray, limit: int = 4) -> list[tuple[np.ndarray, float]]:
    """Quadrilaterals that may hold a code: dense high-contrast patches (grown by the quiet zone) and the light
    label around each one, which shows the perspective best."""
    grad = cv2.morphologyEx(gray, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
    _, bw = cv2.threshold(grad, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    bw = cv2.morphologyEx(bw, cv2.MORPH_CLOSE, np.ones((7, 7), np.uint8))
    bw = cv2.morphologyEx(bw, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    contours, _ = cv2.findContours(bw, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    scored = []
    for cnt in contours:
        area = cv2.contourArea(cnt)
        if area < 300 or area > gray.size / 4:
            continue
        _, (w, h), _ = rect = cv2.minAreaRect(cnt)
        if min(w, h) < 12 or max(w, h) / max(min(w, h), 1.0) > 3.5 or area / (w * h) < 0.5:
            continue
        scored.append((area, cnt, rect))
    out: list[tuple[np.ndarray, float]] = []
    for area, cnt, rect in sorted(scored, key=lambda s: -s[0])[:limit]:
        quad = _quad(cnt)
        out.append((quad if quad is not None else _order(cv2.boxPoints(rect)), 1.3))
        x, y, bw_, bh = cv2.boundingRect(cnt)
        m = int(max(bw_, bh) * 0.6)
        x0, y0 = max(0, x - m), max(0, y - m)
        sub = gray[y0 : y + bh + m, x0 : x + bw_ + m]
        _, lab = cv2.threshold(sub, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        lab = cv2.morphologyEx(lab, cv2.MORPH_CLOSE, np.ones((9, 9), np.uint8))
        inner, _ = cv2.findContours(lab, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        centre = (float(rect[0][0] - x0), float(rect[0][1] - y0))
        for c2 in inner:
            if cv2.pointPolygonTest(c2, centre, False) < 0:
                continue
            q = _quad(c2)
            if q is not None and cv2.contourArea(q) > area * 1.1:
                out.append((q + np.array([x0, y0], np.float32), 1.0))
            break
    return out


def _sharpen(img: np.ndarray) -> np.ndarray:
    blur = cv2.GaussianBlur(img, (0, 0), 1.2)
    return cv2.addWeighted(img, 1.8, blur, -0.8, 0)
