"""Page numbers: find short, isolated text in the margin, recognise it, and accept it only if it is exactly one
of the expected identities with a confidence that its one-character neighbours cannot match.

Guards against a wrong identity, in order: a region (when the stack's layout is known), text that is not part
of a body-text block and has no other text right beside it, an exact match with the greedy reading, a CTC
posterior against every string one edit away and the other candidates, the upside-down reading agreeing, and
two different identities in one frame meaning unknown.
"""

from __future__ import annotations

import math
import time
import unicodedata
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from reward.readers.base import Reading, Seen, unknown
from reward.readers.ocr import OcrEngine, Recognition, TextBox, ctc_log_prob, neighbours

_STRIP = "-–—_.,·:;|()[]{}<>\"'*~ "
_PREFIXES = ("page", "pag.", "pg.", "pg", "p.", "seite", "s.")


def normalise(text: str) -> str:
    """NFKC, lower case, no spaces, no surrounding punctuation, no leading 'page'."""
    t = unicodedata.normalize("NFKC", text).lower().replace(" ", "")
    t = t.strip(_STRIP)
    for p in _PREFIXES:
        if t.startswith(p) and len(t) > len(p) and t[len(p)].isdigit():
            t = t[len(p) :].strip(_STRIP)
            break
    return t


@dataclass(frozen=True)
class PageReaderConfig:
    """Thresholds of the page-number reader (defaults measured with reward/bench.py)."""

    min_confidence: float = 0.97
    min_char_prob: float = 0.6
    min_height_px: float = 9.0
    isolation: float = 0.5  # free space around a number, in its own box heights
    conflict_confidence: float = 0.9
    second_pass: bool = True


class PageReader:
    """Reads the identity printed on a page, constrained to ``candidates``."""

    def __init__(self, engine: OcrEngine, cfg: PageReaderConfig | None = None) -> None:
        self.engine = engine
        self.cfg = cfg or PageReaderConfig()

    def read(
        self,
        image: np.ndarray,
        candidates: Sequence[str],
        region: tuple[float, float, float, float] | None = None,
    ) -> Reading:
        t0 = time.perf_counter()
        cands = {normalise(c): c for c in candidates}
        cands.pop("", None)
        if not cands:
            return unknown("no page-number candidates", elapsed_ms=_ms(t0))
        view, offset, scale = _region(image, region)
        reading = self._pass(view, cands, offset, scale)
        if reading.identity is None and self.cfg.second_pass and not reading.seen_conflict:
            enhanced, up = _enhance(view)
            second = self._pass(enhanced, cands, offset, scale / up, max(enhanced.shape[:2]))
            if second.identity is not None or second.seen_conflict:
                reading = second
        return Reading(reading.identity, reading.confidence, reading.detail, reading.seen, _ms(t0))

    # -- one pass over one view
    def _pass(
        self,
        view: np.ndarray,
        cands: dict[str, str],
        offset: tuple[float, float],
        scale: float,
        det_side: int | None = None,
    ) -> _PassResult:
        boxes = self.engine.detect(view, det_side)
        if not boxes:
            return _PassResult(None, 0.0, "no text found", (), False)
        max_len = max(len(c) for c in cands)
        short, lines = [], []
        for b in boxes:
            if b.height < self.cfg.min_height_px:
                continue
            (short if b.width <= b.height * (1.3 + 0.9 * max_len) else lines).append(b)
        if not short:
            return _PassResult(None, 0.0, "no short text found", (), False)
        body = _body_hull(lines)
        crops = [OcrEngine.crop(view, b.quad, pad=0.15) for b in short]
        upright = self.engine.recognize(crops)
        matched = [i for i, r in enumerate(upright) if normalise(r.text) in cands]
        flips = self.engine.recognize([cv2.rotate(crops[i], cv2.ROTATE_180) for i in matched])
        upside: list[Recognition | None] = [None] * len(crops)
        for i, r in zip(matched, flips, strict=True):
            upside[i] = r
        alphabet = "".join(sorted(set("0123456789").union(*cands)))
        seen: list[Seen] = []
        hits: dict[str, float] = {}
        conflict = False
        for b, rec, flip in zip(short, upright, upside, strict=True):
            text = normalise(rec.text)
            where = _to_frame(b.centre, offset, scale)
            if not text or not all(ch in alphabet for ch in text):
                continue
            why = self._placement(b, short, lines, body)
            if text in cands:
                conf = self._confidence(rec, text, alphabet, list(cands))
                flip_text = "" if flip is None else normalise(flip.text)
                if flip is not None and flip_text in cands and flip_text != text and min(flip.char_probs) > 0.5:
                    why = why or f"upside down it reads {flip_text!r}"
                ok = not why and conf >= self.cfg.min_confidence
                if not ok and not why:
                    why = f"confidence {conf:.3f} below {self.cfg.min_confidence}"
                seen.append(Seen(cands[text], conf, where, ok, why))
                if ok:
                    hits[cands[text]] = max(hits.get(cands[text], 0.0), conf)
                elif not why.startswith("confidence") and conf >= self.cfg.min_confidence:
                    pass  # a candidate string in the body text: ignored, as body numbers are
            else:
                sure = min(rec.char_probs, default=0.0)
                # a confident number that is none of the expected ones, where a page number could be
                is_conflict = not why and sure >= self.cfg.conflict_confidence and text.isdigit()
                seen.append(Seen(text, sure, where, False, "not expected" if is_conflict else why or "unsure"))
                conflict = conflict or is_conflict
        if len(hits) > 1:
            return _PassResult(None, 0.0, f"several expected identities visible: {sorted(hits)}", seen, True)
        if hits and conflict:
            return _PassResult(None, 0.0, "an unexpected number is visible beside the expected one", seen, True)
        if hits:
            ident, conf = next(iter(hits.items()))
            return _PassResult(ident, conf, "page number read", seen, False)
        if conflict:
            return _PassResult(None, 0.0, "only unexpected numbers visible", seen, True)
        return _PassResult(None, 0.0, "no expected page number read", seen, False)

    def _placement(
        self, box: TextBox, short: Sequence[TextBox], lines: Sequence[TextBox], body: np.ndarray | None
    ) -> str:
        """Why this box cannot be a page number ('' when it can): inside body text or with text beside it."""
        c = box.centre
        if body is not None and cv2.pointPolygonTest(body, c, True) > -0.25 * box.height:
            return "inside the body text"
        gap = self.cfg.isolation * box.height
        mine = box.quad.reshape(-1, 1, 2)
        for other in (*short, *lines):
            if other is box:
                continue
            d = _poly_distance(mine, other.quad.reshape(-1, 1, 2))
            if d < gap:
                return "text right beside it"
        return ""

    def _confidence(self, rec: Recognition, text: str, alphabet: str, cands: Sequence[str]) -> float:
        """Posterior of ``text`` against its one-edit neighbours and the other candidates, within its span."""
        if min(rec.char_probs, default=0.0) < self.cfg.min_char_prob:
            return 0.0
        probs = rec.probs
        fold = self.engine.alphabet_matrix(alphabet)
        red = np.clip(probs @ fold, 1e-12, 1.0)
        span = _span(rec, red, len(alphabet) + 1)
        logp = np.log(red[span[0] : span[1]])
        index = {ch: i + 1 for i, ch in enumerate(alphabet)}

        def score(s: str) -> float:
            return ctc_log_prob(logp, [index[ch] for ch in s])

        mine = score(text)
        rivals = [score(s) for s in {*neighbours(text, alphabet), *(c for c in cands if c != text)}]
        total = np.logaddexp.reduce(np.array([mine, *rivals]))
        return float(math.exp(mine - total))


@dataclass(frozen=True)
class _PassResult:
    identity: str | None
    confidence: float
    detail: str
    seen: Sequence[Seen]
    seen_conflict: bool


def _span(rec: Recognition, red: np.ndarray, other: int) -> tuple[int, int]:
    """Time steps of the emitted characters that are not 'other', widened to the blanks around them."""
    emitted = sorted(rec.char_steps)
    steps = [t for t in emitted if int(red[t].argmax()) != other]
    if not steps:
        return 0, red.shape[0]
    lo, hi = steps[0], steps[-1]
    before = [t for t in emitted if t < lo]
    after = [t for t in emitted if t > hi]
    return (before[-1] + 1) if before else 0, after[0] if after else red.shape[0]


def _body_hull(lines: Sequence[TextBox]) -> np.ndarray | None:
    """The convex hull of the long text lines (the body block); None with fewer than two lines."""
    if len(lines) < 2:
        return None
    pts = np.concatenate([b.quad for b in lines]).astype(np.float32)
    return cv2.convexHull(pts)


def _poly_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between two convex quadrilaterals (0 when they overlap)."""
    d = math.inf
    for p in a.reshape(-1, 2):
        d = min(d, -cv2.pointPolygonTest(b, (float(p[0]), float(p[1])), True))
    for p in b.reshape(-1, 2):
        d = min(d, -cv2.pointPolygonTest(a, (float(p[0]), float(p[1])), True))
    return max(0.0, d)


def _region(
    image: np.ndarray, region: tuple[float, float, float, float] | None
) -> tuple[np.ndarray, tuple[float, float], float]:
    """The part of the frame to read, its offset in the frame, and frame pixels per view pixel."""
    if region is None:
        return image, (0.0, 0.0), 1.0
    h, w = image.shape[:2]
    x0, y0, x1, y1 = region
    xa, ya, xb, yb = int(x0 * w), int(y0 * h), max(int(x1 * w), int(x0 * w) + 8), max(int(y1 * h), int(y0 * h) + 8)
    return image[ya:yb, xa:xb], (float(xa), float(ya)), 1.0


def _enhance(view: np.ndarray) -> tuple[np.ndarray, float]:
    """Local contrast (CLAHE on lightness) and, for small views, 1.5x upscaling: a second chance."""
    lab = cv2.cvtColor(view, cv2.COLOR_BGR2LAB)
    lab[..., 0] = cv2.createCLAHE(clipLimit=2.5, tileGridSize=(8, 8)).apply(lab[..., 0])
    out = cv2.cvtColor(lab, cv2.COLOR_LAB2BGR)
    up = 1.5 if max(view.shape[:2]) <= 480 else 1.0
    if up != 1.0:
        out = cv2.resize(out, None, fx=up, fy=up, interpolation=cv2.INTER_CUBIC)
    return out, up


def _to_frame(c: tuple[float, float], offset: tuple[float, float], scale: float) -> tuple[float, float]:
    return offset[0] + c[0] * scale, offset[1] + c[1] * scale


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0
