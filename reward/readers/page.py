"""Page numbers: find short, isolated text where the number is expected, recognise it, and accept it only if it
is exactly one of the expected identities with a confidence that its one-edit neighbours cannot match.

Guards against a wrong identity, in order: the stack's region (where its number appears in the post-grasp
frame), text that lies clear of the body-text block (its hull grown by a line spacing) and has no other text
right beside it, an exact match of the greedy reading, a CTC posterior against every string one edit away and
against the other candidates, without a region (orientation unknown, e.g. a photo) the upside-down reading
not being another candidate (6 and 9), and two different expected identities (or an expected one beside an
unexpected confident number) in one frame meaning unknown.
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

Region = tuple[float, float, float, float]
_STRIP = "-–—_.,·:;|()[]{}<>\"'*~ "
_PREFIXES = ("page", "pag.", "pg.", "pg", "p.", "seite", "s.")
#: Characters a printed style adds around a number: "Page " (5), "- 12 -" (4), "p. " (3).
_STYLE_CHARS = 5


def normalise(text: str) -> str:
    """NFKC, lower case, no spaces, no surrounding punctuation, no leading 'page'."""
    t = unicodedata.normalize("NFKC", text).lower().replace(" ", "")
    t = t.strip(_STRIP)
    for p in _PREFIXES:
        if t.startswith(p) and len(t) > len(p) and t[len(p)].isdigit():
            return t[len(p) :].strip(_STRIP)
    return t


@dataclass(frozen=True)
class PageReaderConfig:
    """Thresholds of the page-number reader (chosen on reward/synth.py frames; see docs/reward.md)."""

    min_confidence: float = 0.97
    """Posterior of the read identity against its one-edit neighbours and the other candidates."""
    min_char_prob: float = 0.6
    """Every character of the greedy reading at least this probable."""
    min_height_px: float = 9.0
    """Text boxes lower than this (in the view the detector saw) are ignored."""
    isolation: float = 0.5
    """Free space around a page number, in its own box heights."""
    body_clearance: float = 1.5
    """A page number's box lies at least this many of the body's line gaps (the free space between the line
    nearest it and the next) clear of the body-text block, counting only lines that are not on its own line
    (a running head's title is not body text)."""
    global_clearance: float = 1.2
    """... and at least this many of the view's median line gaps (a local gap can be misjudged)."""
    own_line_gap: float = 1.5
    """Text on a page number's own line (a running head's title) lies at least this many of its heights away."""
    min_clearance: float = 0.4
    """... and at least this many body line heights clear of it (dense text has almost no line gap)."""
    conflict_confidence: float = 0.9
    """An unexpected number read this surely, where a page number could be, makes the frame unknown."""
    region_side_px: int = 480
    """A region is scaled up (at most 2.5x) to about this many pixels on its long side before detection."""
    second_pass: bool = True
    """When nothing is read, try again on enlarged views (views of at most 640 px)."""
    second_pass_scales: tuple[float, ...] = (1.5, 2.0)
    """... enlarged this many times, one after the other while nothing is read: at 2x digits of 7-10 px reach
    the detector's and recogniser's working size (2x alone read 9 more of the stress set's 80 unread visible
    numbers than 1.5x, and 3 fewer; 2.5x doubles the time again)."""
    lenient_scales: tuple[float, ...] = (1.0, 1.5)
    """... then, while nothing is read, at these scales with lower detector thresholds: blur and glare lower
    the detector's scores, so it drops boxes of soft text that the recogniser can still read."""
    margin_edges: float = 0.06
    """A one-character reading is accepted only when at most this share of the ring around it has edges."""
    head_pitches: float = 1.15
    """... or its centre lies at least this many of the body's line pitches (centre to centre, the body's pitch
    where it is) from the nearest body line: a running head or footer sits further from the
    body than the body's lines from each other, a number of the body's first or last line one pitch. Box
    centres are steadier than the free space between detector boxes, which their padding eats up."""
    max_short: int = 48
    """More isolated short texts than this (sensor noise, a table) is unknown without reading them all."""


@dataclass(frozen=True)
class _View:
    image: np.ndarray
    offset: tuple[float, float]  # frame position of the view's origin
    scale: float  # frame pixels per view pixel
    oriented: bool = False  # the stack's layout (region) is known, so text is upright
    lenient: bool = False  # detect with the lenient thresholds (a second chance)

    def to_frame(self, c: tuple[float, float]) -> tuple[float, float]:
        return self.offset[0] + c[0] * self.scale, self.offset[1] + c[1] * self.scale


@dataclass(frozen=True)
class _Pass:
    identity: str | None
    confidence: float
    detail: str
    seen: tuple[Seen, ...]
    conflict: bool


class PageReader:
    """Reads the identity printed on a page, constrained to ``candidates``."""

    def __init__(self, engine: OcrEngine, cfg: PageReaderConfig | None = None) -> None:
        self.engine = engine
        self.cfg = cfg or PageReaderConfig()

    def read(self, image: np.ndarray, candidates: Sequence[str], region: Region | None = None) -> Reading:
        t0 = time.perf_counter()
        cands = {normalise(c): c for c in candidates}
        cands.pop("", None)
        if not cands:
            return unknown("no page-number candidates", elapsed_ms=_ms(t0))
        view = self._view(image, region)
        result = self._pass(view, cands)
        tries = [(s, False) for s in self.cfg.second_pass_scales]
        tries += [(s, True) for s in self.cfg.lenient_scales]
        for scale, lenient in tries if self.cfg.second_pass else ():
            bigger = _enhance(view, scale, lenient)
            if result.identity is not None or result.conflict or bigger is view:
                break
            second = self._pass(bigger, cands)
            if second.identity is not None or second.conflict:
                result = second
        return Reading(
            result.identity, result.confidence, result.detail, result.seen, _ms(t0), result.conflict
        )

    def _view(self, image: np.ndarray, region: Region | None) -> _View:
        if region is None:
            return _View(image, (0.0, 0.0), 1.0)
        h, w = image.shape[:2]
        x0, y0, x1, y1 = region
        xa, ya = int(x0 * w), int(y0 * h)
        xb, yb = max(math.ceil(x1 * w), xa + 16), max(math.ceil(y1 * h), ya + 16)
        crop = image[ya:yb, xa:xb]
        up = min(2.5, self.cfg.region_side_px / max(crop.shape[:2]))
        if up > 1.05:
            crop = cv2.resize(crop, None, fx=up, fy=up, interpolation=cv2.INTER_CUBIC)
        else:
            up = 1.0
        return _View(crop, (float(xa), float(ya)), 1.0 / up, oriented=True)

    # -- one pass over one view
    def _pass(self, view: _View, cands: dict[str, str]) -> _Pass:
        short, lines, neighbours = self._boxes(view, cands)
        if not short:
            return _Pass(None, 0.0, "no short text found", (), False)
        body = _Body.of(lines)
        # where a box lies decides before what it says: text in the body or beside other text is never read
        # (so a dense page costs no more than a sparse one)
        free = [b for b in short if not self._placement(b, neighbours, body)]
        if not free:
            return _Pass(None, 0.0, "no expected page number read", (), False)
        if len(free) > self.cfg.max_short:
            return _Pass(None, 0.0, f"{len(free)} isolated short texts in view: not a page margin", (), True)
        return self._judge_boxes(view, cands, free)

    def _boxes(
        self, view: _View, cands: dict[str, str]
    ) -> tuple[list[TextBox], list[TextBox], list[TextBox]]:
        """Boxes that may hold a page number (short ones, styled ones like '- 12 -' or 'p. 12', isolated
        large glyphs), the body's text lines, and every box (to judge what lies beside a candidate)."""
        boxes = self.engine.detect(view.image, max(view.image.shape[:2]), view.lenient)
        boxes = [b for b in boxes if b.height >= self.cfg.min_height_px]
        max_len = max(len(c) for c in cands)
        short = [b for b in boxes if b.width <= b.height * (1.3 + 0.9 * max_len)]
        styled = [
            b
            for b in boxes
            if b.height * (1.3 + 0.9 * max_len) < b.width <= b.height * (1.3 + 0.9 * (max_len + _STYLE_CHARS))
        ]
        lines = [b for b in boxes if b.width > b.height * (1.3 + 0.9 * max_len)]
        # lines much taller than the body's are a large glyph merged with the text beside it: not body text
        line_h = float(np.median([b.height for b in lines])) if lines else 0.0
        lines = [b for b in lines if b.height <= 1.6 * line_h]
        # the detector overlooks large isolated glyphs (a bold page number beside small body text)
        groups = glyph_groups(view.image, max(self.cfg.min_height_px, 1.4 * line_h))
        neighbours = [*boxes, *(g for g, _ in groups)]
        for g, n in groups:
            if n <= max_len + 1 and not any(_overlap(g, b) > 0.3 for b in short):
                short.append(g)
        return [*short, *styled], lines, neighbours

    def _judge_boxes(self, view: _View, cands: dict[str, str], short: list[TextBox]) -> _Pass:
        """Recognise the well-placed boxes and decide: one expected identity, several, a conflict, or none."""
        crops = [OcrEngine.crop(view.image, b.quad, pad=0.15) for b in short]
        upright = self.engine.recognize(crops)
        # a registered region fixes the layout and so the orientation; a free reading must rule out 6/9 flips
        matched = (
            [i for i, r in enumerate(upright) if normalise(r.text) in cands] if not view.oriented else []
        )
        upside: dict[int, Recognition] = dict(
            zip(
                matched,
                self.engine.recognize([cv2.rotate(crops[i], cv2.ROTATE_180) for i in matched]),
                strict=True,
            )
        )
        alphabet = "".join(sorted(set("0123456789").union(*cands)))
        seen: list[Seen] = []
        hits: dict[str, float] = {}
        conflict = False
        for i, (b, rec) in enumerate(zip(short, upright, strict=True)):
            text = normalise(rec.text)
            if not text or not all(ch in alphabet for ch in text):
                continue
            where = view.to_frame(b.centre)
            why = ""
            if text in cands:
                conf = self._confidence(rec, text, alphabet, list(cands))
                flip = upside.get(i)
                flip_text = "" if flip is None else normalise(flip.text)
                if flip is not None and flip_text in cands and flip_text != text:
                    if min(flip.char_probs, default=0.0) > 0.5:
                        why = f"upside down it reads {flip_text!r}"
                if not why and conf < self.cfg.min_confidence:
                    why = f"confidence {conf:.3f} below {self.cfg.min_confidence}"
                if not why and len(text) == 1 and not quiet_margin(view.image, b, self.cfg.margin_edges):
                    # one glyph is weak evidence (a stroke of a picture reads as 1): it must sit in a margin
                    why = "a lone glyph without a blank margin around it"
                seen.append(Seen(cands[text], conf, where, not why, why))
                if not why:
                    hits[cands[text]] = max(hits.get(cands[text], 0.0), conf)
            elif text.isdigit():
                sure = min(rec.char_probs, default=0.0)
                # a confident number that is none of the expected ones, where a page number could be
                is_conflict = sure >= self.cfg.conflict_confidence
                conflict = conflict or is_conflict
                seen.append(Seen(text, sure, where, False, "not expected" if is_conflict else "unsure"))
        if len(hits) > 1:
            return _Pass(None, 0.0, f"several expected identities visible: {sorted(hits)}", tuple(seen), True)
        if hits and conflict:
            return _Pass(
                None, 0.0, "an unexpected number is visible beside the expected one", tuple(seen), True
            )
        if hits:
            ident, conf = next(iter(hits.items()))
            return _Pass(ident, conf, "page number read", tuple(seen), False)
        if conflict:
            return _Pass(None, 0.0, "only unexpected numbers visible", tuple(seen), True)
        return _Pass(None, 0.0, "no expected page number read", tuple(seen), False)

    def _placement(self, box: TextBox, boxes: Sequence[TextBox], body: _Body | None) -> str:
        """Why this box cannot be a page number ('' when it can): in or next to body text, or crowded."""
        if body is not None:
            # set apart from the body (the lines not on its own line: a running head's title is not body)
            # by clearly more than the gap between two of the body's lines
            inside = body.distance(box)
            if inside <= 0.0:
                return "in the body text"
            edge = inside - box.height / 2.0
            need = max(
                self.cfg.body_clearance * body.gap_near(box),
                self.cfg.global_clearance * body.gap,
                self.cfg.min_clearance * body.line_h,
            )
            if edge < need and body.pitches_away(box) < self.cfg.head_pitches:
                return "in the body text"
            # a running head's title is far along its line; a word whose neighbours a finger hides is not
            if body.along_own_line(box) < self.cfg.own_line_gap * box.height:
                return "text on its line close beside it"
        gap = self.cfg.isolation * box.height
        mine = box.quad.reshape(-1, 1, 2)
        across = set() if body is None else {id(b) for b in body.lines if body.across(b, box)}
        for other in boxes:
            # text of about its size right beside it: a word of a sentence or a cell of a table (a box that
            # holds this one is the detector's or the grouping's view of the same text); a body line above
            # or below was judged by the clearance from the body, in line pitches, above
            if (
                other is box
                or not 0.6 * box.height <= other.height <= 1.6 * box.height
                or id(other) in across
            ):
                continue
            if _rect_gap(box, other) >= gap or _overlap(box, other) > 0.5:
                continue
            if _poly_distance(mine, other.quad.reshape(-1, 1, 2)) < gap:
                return "text right beside it"
        return ""

    def _confidence(self, rec: Recognition, text: str, alphabet: str, cands: Sequence[str]) -> float:
        """Posterior of ``text`` against its one-edit neighbours and the other candidates, within its span."""
        if min(rec.char_probs, default=0.0) < self.cfg.min_char_prob:
            return 0.0
        red = np.clip(rec.probs @ self.engine.alphabet_matrix(alphabet), 1e-12, 1.0)
        lo, hi = _span(rec, red, len(alphabet) + 1)
        logp = np.log(red[lo:hi])
        index = {ch: i + 1 for i, ch in enumerate(alphabet)}

        def score(s: str) -> float:
            return ctc_log_prob(logp, [index[ch] for ch in s])

        mine = score(text)
        rivals = [score(s) for s in {*neighbours(text, alphabet), *(c for c in cands if c != text)}]
        total = float(np.logaddexp.reduce(np.array([mine, *rivals])))
        return math.exp(mine - total)


@dataclass(frozen=True)
class _Body:
    """The body-text block: its long text lines, their line spacing (pixels) and the normal to the lines."""

    lines: tuple[TextBox, ...]
    spacing: float
    normal: tuple[float, float]

    @classmethod
    def of(cls, lines: Sequence[TextBox]) -> _Body | None:
        if not lines:
            return None
        heights = np.array([b.height for b in lines])
        spacing = 2.0 * float(np.median(heights))
        normal = (0.0, 1.0)
        if len(lines) >= 2:
            top = np.array([b.quad[1] - b.quad[0] for b in lines], dtype=np.float64)
            ang = math.atan2(float(np.median(top[:, 1])), float(np.median(top[:, 0])))
            normal = (-math.sin(ang), math.cos(ang))
            offs = np.sort(np.array([float(np.dot(b.quad.mean(axis=0), normal)) for b in lines]))
            gaps = np.diff(offs)
            gaps = gaps[gaps > 0.6 * float(np.median(heights))]
            if len(gaps):
                spacing = float(np.median(gaps))
        return cls(tuple(lines), spacing, normal)

    def _offset(self, b: TextBox) -> float:
        return float(np.dot(b.quad.mean(axis=0), np.array(self.normal)))

    def distance(self, box: TextBox) -> float:
        """Distance of the box's centre from the block of the lines not on its own line (0 or less inside
        it; infinite when every line is on its line). A box with body lines both above and below it, not
        far along the lines from either, is inside (a word of a line whose neighbours a finger hides)."""
        rel = [(b, *_line_offset(b, box)) for b in self.lines if b is not box]
        others = [(b, off, along) for b, off, along in rel if abs(off) >= 0.5 * max(b.height, box.height)]
        if not others:
            return math.inf
        # lines of about the box's size (a display-size number beside the body is not one of its words)
        alike = [(b, off, along) for b, off, along in others if b.height >= 0.6 * box.height]
        near = [off for _, off, along in alike if abs(off) <= 1.5 * self.spacing and along < 3.0 * box.height]
        if any(o > 0 for o in near) and any(o < 0 for o in near):
            return 0.0
        pts = np.concatenate([b.quad for b, _, _ in others]).astype(np.float32)
        c = box.centre
        hull = float(-cv2.pointPolygonTest(cv2.convexHull(pts), (float(c[0]), float(c[1])), True))
        # a line above or below that reaches to within a few heights along its direction: the space across
        # to it counts, not the way around the block's corner
        across = [abs(off) - b.height / 2.0 for b, off, along in alike if along < 3.0 * box.height]
        return min([hull, *across])

    def pitches_away(self, box: TextBox) -> float:
        """The box centre's distance across the lines from the nearest body line beside it (within three
        of its heights along the line), in the body's line pitches where it is (that line to the next ones
        beyond it, see below; docs/decisions/0018-running-head-pitch-where-it-is.md). 0 when it cannot be
        told."""
        rel = [(b, *_line_offset(b, box)) for b in self.lines if b is not box]
        rows = sorted(
            (
                off
                for b, off, along in rel
                if along < 3.0 * box.height and abs(off) >= 0.5 * max(b.height, box.height)
            ),
            key=abs,
        )
        if not rows or self.spacing <= 0:
            return 0.0
        first = rows[0]
        side = sorted(abs(o) for o in rows if (o > 0) == (first > 0))
        # the body's own rows beyond the nearest one (boxes of one row, a row split in two, merged)
        beyond: list[float] = []
        for o in side:
            if o - (beyond[-1] if beyond else abs(first)) >= 0.5 * box.height:
                beyond.append(o)
        if not beyond:
            return 0.0
        steps = np.diff([abs(first), *beyond[:3]])
        # the body's pitch right there, from its next rows: the median of three steps (one spurious or missed
        # row is outvoted), else the larger step (a missed row only makes the number seem nearer: abstain);
        # the view's median pitch is not used, perspective changes the pitch across a tilted page
        local = float(np.median(steps)) if len(steps) >= 3 else float(steps.max())
        return abs(first) / local

    def across(self, line: TextBox, box: TextBox) -> bool:
        """Whether a body line lies above or below the box rather than on its own line."""
        return abs(_line_offset(line, box)[0]) >= 0.5 * max(line.height, box.height)

    def along_own_line(self, box: TextBox) -> float:
        """The gap, along the line, to the nearest text line of about its size on the box's own line
        (infinite if none)."""
        gaps = [
            along
            for b, off, along in ((b, *_line_offset(b, box)) for b in self.lines if b is not box)
            if abs(off) < 0.5 * max(b.height, box.height) and b.height >= 0.6 * box.height
        ]
        return min(gaps, default=math.inf)

    def gap_near(self, box: TextBox) -> float:
        """Free space between the body line nearest the box and the next line beyond it (pixels): the line
        gap where the box is, which perspective makes larger near the camera than far from it."""
        mine = self._offset(box)
        rows = sorted(
            ((self._offset(b) - mine, b.height) for b in self.lines if b is not box),
            key=lambda r: abs(r[0]),
        )
        rows = [r for r in rows if abs(r[0]) >= 0.5 * max(r[1], box.height)]
        if not rows:
            return self.gap
        first = rows[0]
        beyond = [
            r
            for r in rows
            if (r[0] > 0) == (first[0] > 0) and abs(r[0]) - abs(first[0]) >= 0.5 * max(r[1], first[1])
        ]
        if not beyond:
            return self.gap
        nxt = beyond[0]
        return max(0.0, abs(nxt[0]) - abs(first[0]) - (nxt[1] + first[1]) / 2.0)

    @property
    def line_h(self) -> float:
        return float(np.median([b.height for b in self.lines]))

    @property
    def gap(self) -> float:
        """Free space between two consecutive body lines (pixels), over the whole view."""
        return max(0.0, self.spacing - self.line_h)


def _line_offset(line: TextBox, box: TextBox) -> tuple[float, float]:
    """Where a box lies from a text line, in the line's own direction (perspective tilts lines differently):
    its signed distance across the line, and the gap along it beyond the line's ends (0 beside it)."""
    q = line.quad.astype(np.float64)
    u = (q[1] - q[0]) + (q[2] - q[3])
    u /= max(float(np.linalg.norm(u)), 1e-9)
    n = np.array([-u[1], u[0]])
    c = np.array(box.centre) - q.mean(axis=0)
    along = q @ u
    mine = box.quad.astype(np.float64) @ u
    gap = max(0.0, float(along.min() - mine.max()), float(mine.min() - along.max()))
    return float(c @ n), gap


def glyph_groups(image: np.ndarray, min_h: float) -> list[tuple[TextBox, int]]:
    """Dark (or light) blobs of glyph size grouped into words, with their glyph counts: text the detector may
    have missed."""
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    h_img = gray.shape[0]
    out: list[tuple[TextBox, int]] = []
    block = int(max(15, 2 * round(min_h * 1.5) + 1))
    for polarity in (cv2.THRESH_BINARY_INV, cv2.THRESH_BINARY):
        bw = cv2.adaptiveThreshold(gray, 255, cv2.ADAPTIVE_THRESH_MEAN_C, polarity, block | 1, 12)
        n, _, stats, _ = cv2.connectedComponentsWithStats(bw, connectivity=8)
        st = stats[1:n].astype(np.float64)
        w_, h_ = st[:, 2], np.maximum(st[:, 3], 1.0)
        keep = (
            (h_ >= min_h)
            & (h_ <= 0.5 * h_img)
            & (w_ / h_ >= 0.12)
            & (w_ / h_ <= 1.4)
            & (st[:, 4] / (w_ * h_) >= 0.12)
            & (st[:, 4] / (w_ * h_) <= 0.9)
        )
        comps = sorted((int(x), int(y), int(w), int(h)) for x, y, w, h in stats[1:n][keep][:, :4])
        used = [False] * len(comps)
        for i, (x, y, w, h) in enumerate(comps):
            if used[i]:
                continue
            group = [(x, y, w, h)]
            used[i] = True
            for j in range(i + 1, len(comps)):
                if used[j]:
                    continue
                gx, gy, gw, gh = group[-1]
                x2, y2, _, h2 = comps[j]
                if x2 - (gx + gw) > 0.6 * gh:
                    break  # sorted by x: every later blob lies further right
                overlap = min(gy + gh, y2 + h2) - max(gy, y2)
                if 0 <= x2 - (gx + gw) <= 0.6 * gh and overlap >= 0.6 * min(gh, h2) and 0.7 <= h2 / gh <= 1.4:
                    group.append(comps[j])
                    used[j] = True
            x0 = min(g[0] for g in group)
            y0 = min(g[1] for g in group)
            x1 = max(g[0] + g[2] for g in group)
            y1 = max(g[1] + g[3] for g in group)
            pad = 0.25 * (y1 - y0)
            q = np.array(
                [[x0 - pad, y0 - pad], [x1 + pad, y0 - pad], [x1 + pad, y1 + pad], [x0 - pad, y1 + pad]],
                np.float32,
            )
            q[:, 0] = np.clip(q[:, 0], 0, gray.shape[1] - 1)
            q[:, 1] = np.clip(q[:, 1], 0, gray.shape[0] - 1)
            out.append((TextBox(q), len(group)))
    return out


def quiet_margin(image: np.ndarray, box: TextBox, max_edges: float) -> bool:
    """Whether the ring around a box (out to 0.6 of its height) is blank paper: at most ``max_edges`` of its
    pixels have a gradient of half the glyph's own strongest ones."""
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    x0, y0, x1, y1 = box.bounds
    pad = 0.6 * box.height
    h, w = gray.shape
    xa, ya = max(0, int(x0 - pad)), max(0, int(y0 - pad))
    xb, yb = min(w, int(x1 + pad) + 1), min(h, int(y1 + pad) + 1)
    sub = gray[ya:yb, xa:xb].astype(np.float32)
    if sub.size == 0:
        return False
    mag = cv2.magnitude(cv2.Sobel(sub, cv2.CV_32F, 1, 0), cv2.Sobel(sub, cv2.CV_32F, 0, 1))
    inner = np.zeros(sub.shape, bool)
    inner[int(y0 - ya) : int(y1 - ya) + 1, int(x0 - xa) : int(x1 - xa) + 1] = True
    if not inner.any() or inner.all():
        return False
    strong = 0.5 * float(np.percentile(mag[inner], 95))
    return strong > 0 and float((mag[~inner] > strong).mean()) <= max_edges


def _overlap(a: TextBox, b: TextBox) -> float:
    """Intersection over the smaller box's area, of the two boxes' bounding rectangles."""
    ax0, ay0, ax1, ay1 = a.bounds
    bx0, by0, bx1, by1 = b.bounds
    iw = max(0.0, min(ax1, bx1) - max(ax0, bx0))
    ih = max(0.0, min(ay1, by1) - max(ay0, by0))
    small = min((ax1 - ax0) * (ay1 - ay0), (bx1 - bx0) * (by1 - by0))
    return iw * ih / small if small > 0 else 0.0


def _rect_gap(a: TextBox, b: TextBox) -> float:
    """Distance between the two boxes' bounding rectangles (0 when they overlap): a cheap lower bound."""
    ax0, ay0, ax1, ay1 = a.bounds
    bx0, by0, bx1, by1 = b.bounds
    return math.hypot(max(0.0, bx0 - ax1, ax0 - bx1), max(0.0, by0 - ay1, ay0 - by1))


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


def _poly_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between two convex quadrilaterals (0 when they overlap)."""
    d = math.inf
    for p in a.reshape(-1, 2):
        d = min(d, -cv2.pointPolygonTest(b, (float(p[0]), float(p[1])), True))
    for p in b.reshape(-1, 2):
        d = min(d, -cv2.pointPolygonTest(a, (float(p[0]), float(p[1])), True))
    return max(0.0, d)


def _enhance(view: _View, scale: float, lenient: bool = False) -> _View:
    """A second chance for small or soft text: the view enlarged ``scale`` times (small views only). Local
    contrast enhancement (CLAHE) was tried as well and read fewer numbers on the independent stress set."""
    if lenient and scale == 1.0:
        return _View(view.image, view.offset, view.scale, view.oriented, True)
    if max(view.image.shape[:2]) <= 640 and scale > 1.0:
        out = cv2.resize(view.image, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
        return _View(out, view.offset, view.scale / scale, view.oriented, lenient)
    return view


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0
