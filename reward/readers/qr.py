"""QR codes with zxing-cpp: a decoded payload is exact (Reed-Solomon checked), so the only questions are whether
it is one of the expected identities and whether the frame shows one identity or several.

The rule that keeps a reading from ever being wrong (docs/reward.md, section 4, "The rule"): every code-shaped
patch of the frame must be explained. A patch is explained by a decoded code that covers it; a patch that
carries a QR finder pattern (or a symbol the decoder located but could not correct) and does not decode may be
the true top layer's code, covered or blurred, so a decoded code beside it is not evidence of what is on top
and the answer is unknown. Two expected codes decoded in one frame are unknown too: which layer lies on top is
then a question of geometry that a single frame cannot settle without a registered region.

A patch that no attempt decoded gets second chances (warped square, thresholded, smoothed, and while nothing
has decoded, deconvolved for motion and defocus); whatever they decode is Reed-Solomon checked evidence, and
the rule above is applied to every code decoded.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from reward.readers.base import Reading, Seen, unknown
from reward.readers.occlusion import (
    Grid,
    OcclusionConfig,
    decoded_above,
    finder_sizes,
    fits_code,
    fits_grid,
    fits_lattice,
    held_above,
    ink_label_edges,
    lattice_pitch,
    levels,
    lies_under,
    surface,
)


@dataclass(frozen=True)
class QrReaderConfig:
    """Which extra attempts a frame gets and what counts as an undecoded code beside a decoded one."""

    retries: bool = True
    """Warp, threshold and enlarge code-shaped patches that the plain decode did not read."""
    patch_limit: int = 6
    """At most this many code-shaped patches are examined per frame (largest first)."""
    min_patch_ratio: float = 0.5
    """Beside a decoded code, an undecoded patch without a finder pattern counts as another code when its
    unexplained part is at least this fraction of the decoded code's side, squared."""
    min_dark_share: float = 0.25
    """... and between this share and its complement of its pixels are dark (QR modules are about half)."""
    min_edge_share: float = 0.02
    """... and at least this share of its pixels lie on edges between ink and label (a code's modules; glare
    on a fabric or a label's outline has none)."""
    min_cluster_modules: int = 6
    """Beside a decoded code, this many dark blobs of its module size clustered in two dimensions are the
    visible part of another code (between fingers, at the frame's edge), even without a finder pattern."""
    min_field_density: float = 0.4
    """Beside a decoded code, a field of ink-to-label edges at least this dense (relative to the decoded
    code's own, measured the same way, so blur lowers both) over ``min_cluster_modules`` squared modules is
    the visible part of another code, also where blur keeps its modules from being told apart."""
    occlusion: bool = True
    """Decide frames with other codes in view when every other one lies under the accepted code's layer."""
    deblur: bool = True
    """Give a code-shaped patch that no other attempt decoded a last chance: undo motion blur along the
    patch's direction of least gradient energy (a few lengths) and defocus, by Wiener deconvolution."""
    deblur_patches: int = 2
    """At most this many patches per frame get it, and only while no code has decoded (each costs about
    10-30 ms)."""
    motion_lengths: tuple[float, ...] = (4.0, 7.0, 10.0)
    """Motion blur lengths tried (pixels): a hand-held or moving wrist camera smears 3-13 px at 30 fps."""
    defocus_sigmas: tuple[float, ...] = (1.5,)
    """Defocus blurs tried (Gaussian sigma, pixels)."""


@dataclass(frozen=True)
class Code:
    """A decoded symbol: its payload and its corners in frame pixels (clockwise from top-left)."""

    text: str
    quad: np.ndarray
    version: str = ""
    """The symbol's version as the decoder reports it (sets its module count), "" when unknown."""
    micro: bool = False

    @property
    def centre(self) -> tuple[float, float]:
        c = self.quad.mean(axis=0)
        return float(c[0]), float(c[1])

    @property
    def side(self) -> float:
        return float(np.sqrt(max(cv2.contourArea(self.quad.astype(np.float32)), 1.0)))


@dataclass(frozen=True)
class Scan:
    """Everything code-like in a frame: the decoded codes and the patches that look like a code but did not
    decode (centres in frame pixels)."""

    codes: tuple[Code, ...] = ()
    undecoded: tuple[tuple[float, float], ...] = field(default=())
    patches: tuple[np.ndarray, ...] = field(default=())
    """Each undecoded thing's quadrilateral in frame pixels (same order as ``undecoded``)."""


class QrReader:
    """Decodes QR and Micro QR codes and keeps the ones the registry expects."""

    def __init__(self, cfg: QrReaderConfig | None = None) -> None:
        import zxingcpp

        self.cfg = cfg or QrReaderConfig()
        self.occ = OcclusionConfig()
        self._zx = zxingcpp
        self._formats = zxingcpp.barcode_formats_from_str("QRCode,MicroQRCode")

    def decode(self, image: np.ndarray) -> list[tuple[str, tuple[float, float]]]:
        """Every payload found, with its centre in frame pixels."""
        return [(c.text, c.centre) for c in self.scan(image).codes]

    def scan(self, image: np.ndarray) -> Scan:
        """Decode the frame, then examine every code-shaped patch that no decoded code covers."""
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        codes, located = self._read(gray)
        undecoded: list[np.ndarray] = []
        deblurs = 0
        for quad, grow in code_quads(gray, self.cfg.patch_limit):
            if self.cfg.retries and not any(_covers(c.quad, quad) for c in codes):
                got = self._warped(gray, quad, grow)
                # the last chance, while nothing has decoded (beside a decoded code, an undecoded patch is
                # almost always a code partly covered or cut by the frame's edge, which no filter restores)
                if not got and not codes and self.cfg.deblur and deblurs < self.cfg.deblur_patches:
                    deblurs += 1
                    got = self._deblurred(gray, quad, grow)
                codes += [c for c in got if c.text not in {k.text for k in codes}]
            # what is left of the patch once every decoded code is blanked out: another code, or nothing
            if self._code_like(gray, quad, codes):
                undecoded.append(quad)
        if not codes and self.cfg.retries:
            codes = self._whole_frame_retries(gray)
        for q in located:  # symbols the decoder found but could not correct
            if not any(_covers(c.quad, q, 0.3) for c in codes):
                undecoded.append(q)
        if codes and not undecoded:
            undecoded += [_square(x, y, side * 1.2) for x, y, side in self._stray_finders(gray, codes)]
        if codes and not undecoded:
            undecoded += module_clusters(gray, codes, self.cfg.min_cluster_modules)
        if codes and not undecoded:
            undecoded += edge_fields(gray, codes, self.cfg.min_cluster_modules, self.cfg.min_field_density)
        return Scan(tuple(codes), tuple(_centre(q) for q in undecoded), tuple(undecoded))

    def _warped(self, gray: np.ndarray, quad: np.ndarray, grow: float) -> list[Code]:
        """A code seen at a slant or blurred: warp the patch square and decode it alone."""
        side = 264
        dst = np.array([[0, 0], [side, 0], [side, side], [0, side]], np.float32)
        src = _grow(quad, grow)
        m = cv2.getPerspectiveTransform(src, dst)
        crop = cv2.warpPerspective(
            gray, m, (side, side), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE
        )
        views = (
            crop,
            cv2.adaptiveThreshold(crop, 255, cv2.ADAPTIVE_THRESH_GAUSSIAN_C, cv2.THRESH_BINARY, 31, 3),
            cv2.GaussianBlur(crop, (0, 0), 2.0),
        )
        back = np.linalg.inv(m)
        for view in views:
            hits, _ = self._read(view)
            if hits:
                return [
                    Code(
                        h.text,
                        cv2.perspectiveTransform(h.quad.reshape(-1, 1, 2), back).reshape(4, 2),
                        h.version,
                        h.micro,
                    )
                    for h in hits
                ]
        return []

    def _deblurred(self, gray: np.ndarray, quad: np.ndarray, grow: float) -> list[Code]:
        """A patch smeared by motion or out of focus: deconvolve a crop around it with each kernel of a short
        list and decode it at its size, enlarged 2x, and warped square as in ``_warped`` (a steep tilt
        squeezes the modules one way, which the decoder's own sampling misses once they are blurred). A
        decoded symbol is Reed-Solomon checked, so what deconvolution yields is the code's payload or
        nothing; the kernels only change which codes decode."""
        x, y, w, h = cv2.boundingRect(_grow(quad, 1.5))
        x0, y0 = max(0, x), max(0, y)
        crop = gray[y0 : min(gray.shape[0], y + h), x0 : min(gray.shape[1], x + w)]
        if min(crop.shape) < 32:
            return []
        pad = 16
        padded = cv2.copyMakeBorder(crop, pad, pad, pad, pad, cv2.BORDER_REFLECT).astype(np.float32)
        spectrum = np.fft.rfft2(padded)
        for k in deblur_kernels(crop, self.cfg.motion_lengths, self.cfg.defocus_sigmas):
            sharp = _wiener(spectrum, padded.shape, k, 0.02)[pad:-pad, pad:-pad]
            for img, scale in (
                (sharp, 1.0),
                (cv2.resize(sharp, None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC), 0.5),
            ):
                found, _ = self._read(img, scale)
                if found:
                    off = np.array([x0, y0], np.float32)
                    return [Code(c.text, c.quad + off, c.version, c.micro) for c in found]
            frame = gray.copy()
            frame[y0 : y0 + crop.shape[0], x0 : x0 + crop.shape[1]] = sharp
            warped = self._warped(frame, quad, grow)
            if warped:
                return warped
        return []

    def _whole_frame_retries(self, gray: np.ndarray) -> list[Code]:
        clahe = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(8, 8)).apply(gray)
        for img, scale in (
            (clahe, 1.0),
            (cv2.resize(gray, None, fx=2.0, fy=2.0, interpolation=cv2.INTER_CUBIC), 0.5),
            (_sharpen(cv2.resize(clahe, None, fx=2.0, fy=2.0, interpolation=cv2.INTER_CUBIC)), 0.5),
        ):
            found, _ = self._read(img, scale)
            if found:
                return found
        return []

    def _code_like(self, gray: np.ndarray, quad: np.ndarray, codes: Sequence[Code]) -> bool:
        """Whether what is left of a patch, once every decoded code is blanked out, is another code: it
        carries a finder pattern; or, beside a decoded code, it is a patch of about a code's size whose
        pixels are dark and light in code-like shares (text is mostly paper, fabric has no such contrast)."""
        x, y, w, h = cv2.boundingRect(_grow(quad, 1.15))
        x0, y0 = max(0, x), max(0, y)
        sub = gray[y0 : y + h, x0 : x + w].copy()
        if sub.size == 0:
            return False
        inside = np.zeros(sub.shape, np.uint8)
        cv2.fillConvexPoly(inside, np.round(quad - (x0, y0)).astype(np.int32), 1)
        for c in codes:
            poly = np.round(_grow(c.quad, 1.15) - (x0, y0)).astype(np.int32)
            cv2.fillConvexPoly(sub, poly, 255)
            cv2.fillConvexPoly(inside, poly, 0)
        if finder_patterns(sub) > 0:
            return True
        if not codes:
            return False
        rest = sub[inside > 0]
        code_side = max(c.side for c in codes)
        if rest.size < (self.cfg.min_patch_ratio * code_side) ** 2 or float(rest.std()) < 25.0:
            return False
        t, _ = cv2.threshold(rest.reshape(-1, 1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        dark = float((rest <= t).mean())
        if not self.cfg.min_dark_share <= dark <= 1.0 - self.cfg.min_dark_share:
            return False
        lv = levels(gray, max(codes, key=lambda c: c.side).quad)
        if lv is None:
            return True
        edges = ink_label_edges(sub, lv)[0][inside > 0]
        return float(edges.mean()) >= self.cfg.min_edge_share

    def _stray_finders(self, gray: np.ndarray, codes: Sequence[Code]) -> list[tuple[float, float, float]]:
        """Finder patterns outside every decoded code, of a size another layer's code could have: the corner
        of a code that a finger, a fold or the frame's edge keeps from being a code-shaped patch."""
        masked = gray.copy()
        for c in codes:
            cv2.fillConvexPoly(masked, np.round(_grow(c.quad, 1.15)).astype(np.int32), 255)
        smallest = min(c.side for c in codes)
        # a finder is 7 modules of a symbol of at least 21: about a third of the code's side at most
        lo = self.cfg.min_patch_ratio * smallest * 7.0 / 45.0
        found = [
            f for block in {_odd(int(smallest / 3)), _odd(int(smallest))} for f in finders(masked, block)
        ]
        return [(x, y, side) for x, y, side in found if side >= lo]

    def _read(self, img: np.ndarray, scale: float = 1.0) -> tuple[list[Code], list[np.ndarray]]:
        """Decoded codes, and the quadrilaterals of symbols located but not decoded."""
        codes: list[Code] = []
        located: list[np.ndarray] = []
        for r in self._zx.read_barcodes(img, formats=self._formats, return_errors=True):
            p = r.position
            quad = np.array(
                [[q.x, q.y] for q in (p.top_left, p.top_right, p.bottom_right, p.bottom_left)], np.float32
            )
            quad *= scale
            if r.valid:
                extra = r.extra if isinstance(r.extra, dict) else {}
                micro = r.format == self._zx.BarcodeFormat.MicroQRCode
                codes.append(Code(str(r.text), quad, str(extra.get("Version", "")), micro))
            else:
                located.append(quad)
        return codes, located

    def read(self, image: np.ndarray, candidates: Sequence[str]) -> Reading:
        t0 = time.perf_counter()
        expected = set(candidates)
        scan = self.scan(image)
        ms = (time.perf_counter() - t0) * 1000.0
        seen = tuple(
            Seen(c.text, 1.0, c.centre, c.text in expected, "" if c.text in expected else "not expected")
            for c in scan.codes
        ) + tuple(Seen("", 0.0, u, False, "code-shaped, not decoded") for u in scan.undecoded)
        hits = sorted({c.text for c in scan.codes if c.text in expected})
        others = sorted({c.text for c in scan.codes if c.text not in expected})
        if not scan.codes:
            if scan.undecoded:
                return unknown("a code is in view but did not decode", seen, ms, conflict=True)
            return unknown("no QR code decoded", elapsed_ms=ms)
        if hits and not others and (len(hits) > 1 or scan.undecoded):
            top = self._on_top(image, scan, hits)
            ms = (time.perf_counter() - t0) * 1000.0
            if top is not None:
                return Reading(
                    top, 1.0, "QR code decoded; every other code in view lies under its layer", seen, ms
                )
        if len(hits) > 1:
            return unknown(f"several expected codes visible: {hits}", seen, ms, conflict=True)
        if hits and others:
            return unknown(
                f"an unexpected code is visible beside {hits[0]!r}: {others}", seen, ms, conflict=True
            )
        if not hits:
            return unknown(f"only unexpected codes visible: {others}", seen, ms, conflict=True)
        if scan.undecoded:
            return unknown(
                f"a code-shaped patch beside {hits[0]!r} did not decode: it may be the layer on top",
                seen,
                ms,
                conflict=True,
            )
        return Reading(hits[0], 1.0, "QR code decoded", seen, ms)

    def _on_top(self, image: np.ndarray, scan: Scan, hits: Sequence[str]) -> str | None:
        """The one expected code under whose layer every other code-shaped thing in view lies (occlusion
        evidence, reward/readers/occlusion.py), or None."""
        if not self.cfg.occlusion:
            return None
        bgr = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        lab = cv2.cvtColor(cv2.medianBlur(bgr, 3), cv2.COLOR_BGR2LAB).astype(np.float32)
        winners = []
        for x in (c for c in scan.codes if c.text in hits):
            grid = Grid.of(x.quad, x.version, x.micro)
            under = None if grid is None else surface(lab, gray, x.quad, grid, self.occ)
            if grid is None or under is None:
                continue
            others = [
                [(c.quad, _fits_decoded(grid, c, self.occ))]
                for c in scan.codes
                if c.text != x.text and not _decoded_above(grid, c, self.occ)
            ]
            for group in _overlapping(scan.patches):  # the patches of one partly hidden code
                sizes = [v for q in group for v in finder_sizes(gray, q, grid, x.quad)]
                pitch = _group_pitch(gray, group, grid, x.quad)
                if held_above(sizes, pitch, self.occ):
                    continue  # a layer held nearer the camera than x's: not the stack's top
                fits = fits_grid(sizes, self.occ) or fits_lattice(sizes, pitch, self.occ)
                others.append([(q, fits) for q in group])
            if all(
                any(lies_under(lab, x.quad, grid, under, q, fits, self.occ) for q, fits in group)
                for group in others
            ):
                winners.append(x.text)
        return winners[0] if len(winners) == 1 else None


def finder_patterns(gray: np.ndarray) -> int:
    """How many QR finder patterns a patch holds (see ``finders``)."""
    return len(finders(gray, _odd(max(gray.shape) // 4)))


def finders(gray: np.ndarray, block: int) -> list[tuple[float, float, float]]:
    """QR finder patterns (a dark square ring, a light ring, a dark core: nested 7:5:3) at either polarity,
    as (x, y, side) in pixels; ``block`` is the local threshold's window."""
    out: list[tuple[float, float, float]] = []
    for img in (gray, 255 - gray):
        bw = cv2.adaptiveThreshold(img, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, block, 5)
        contours, hier = cv2.findContours(bw, cv2.RETR_TREE, cv2.CHAIN_APPROX_SIMPLE)
        if hier is None:
            continue
        h = hier[0]
        for i, cnt in enumerate(contours):
            child = h[i][2]
            if child < 0 or h[child][2] < 0:
                continue
            outer = cv2.contourArea(cnt)
            if outer < 40:
                continue
            inner = cv2.contourArea(contours[h[child][2]])
            mid = cv2.contourArea(contours[child])
            if not (0.08 <= inner / outer <= 0.35 and 0.3 <= mid / outer <= 0.75):
                continue
            (cx, cy), (w, hh), _ = cv2.minAreaRect(cnt)
            if max(w, hh) / max(min(w, hh), 1.0) <= 1.6 and outer / max(w * hh, 1.0) >= 0.7:
                out.append((float(cx), float(cy), float(np.sqrt(outer))))
    return out


def _odd(v: int) -> int:
    v = max(11, v)
    return v if v % 2 else v + 1


def module_clusters(gray: np.ndarray, codes: Sequence[Code], min_modules: int) -> list[np.ndarray]:
    """What is left in view of a code that fingers or the frame's edge cut down below a code-shaped patch:
    outside every decoded code, windows of four of its modules that hold mostly ink and label paper (the
    decoded code's own levels), 15 % or more of each, with edges into ink both along the rows and the
    columns (a finger's edge runs one way) and ink runs of a module or more (text's strokes are thin).
    Returns the rotated box of each cluster
    of such windows covering at least ``min_modules`` squared modules."""
    pitch = min(c.side / (Grid.of(c.quad, c.version, c.micro) or Grid(np.eye(3), 25)).n for c in codes)
    outside = np.ones(gray.shape, bool)
    inside = np.zeros(gray.shape, np.uint8)
    for c in codes:
        cv2.fillConvexPoly(inside, np.round(c.quad).astype(np.int32), 1)
        grown = np.zeros(gray.shape, np.uint8)
        cv2.fillConvexPoly(grown, np.round(_grow(c.quad, 1.35)).astype(np.int32), 1)
        outside &= grown == 0
    sym = gray[inside > 0]
    ink_lv, paper_lv = float(np.percentile(sym, 15)), float(np.percentile(sym, 85))
    if paper_lv - ink_lv < 40:
        return []
    band = 0.25 * (paper_lv - ink_lv)  # a grey between the two (most fabrics, a finger) is neither
    ink = (np.abs(gray.astype(np.float32) - ink_lv) < band) & outside
    paper = (np.abs(gray.astype(np.float32) - paper_lv) < band) & outside
    win = max(7, int(4 * pitch))
    f = np.float32

    def mean(m: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(m.astype(f), -1, (win, win), normalize=True, borderType=cv2.BORDER_CONSTANT)

    h_tr = np.zeros(gray.shape, bool)
    # an edge: ink and paper within two pixels of each other along the row (blur puts greys between)
    near_p = cv2.dilate(paper.astype(np.uint8), np.ones((1, 5), np.uint8)) > 0
    h_tr[:, 1:] = ink[:, 1:] & ~ink[:, :-1] & near_p[:, 1:]
    v_tr = np.zeros(gray.shape, bool)
    near_pv = cv2.dilate(paper.astype(np.uint8), np.ones((5, 1), np.uint8)) > 0
    v_tr[1:, :] = ink[1:, :] & ~ink[:-1, :] & near_pv[1:, :]
    mi, mp = mean(ink), mean(paper)
    like = (mi >= 0.15) & (mp >= 0.15) & (mi + mp >= 0.6)
    mh, mv = mean(h_tr), mean(v_tr)
    like &= ((mh + mv) * win >= 1.5) & (np.minimum(mh, mv) * win >= 0.4)  # a finger's edge runs one way
    # ink runs of a module or more both ways (about two on average): modules, not the thin strokes of text
    like &= (mi >= 0.8 * pitch * mh) & (mi >= 0.8 * pitch * mv)
    n, _, stats, _ = cv2.connectedComponentsWithStats(like.astype(np.uint8))
    out = []
    for k in range(1, n):
        x, y, w, h, area = stats[k]
        if area >= (min_modules * pitch) ** 2 / 4:
            pts = np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], np.float32)
            out.append(_order(pts))
    return out


def edge_fields(
    gray: np.ndarray, codes: Sequence[Code], min_modules: int, min_density: float
) -> list[np.ndarray]:
    """Fields of edges between ink and label (the decoded code's own levels) outside every decoded code, in
    both of its module directions (a finger's or a fabric's edge runs one way), each as dense as at least
    ``min_density`` of the decoded code's own: what a code partly covered, cut by the frame's edge or
    smeared by motion leaves in view. Returns the bounding box of each field that covers at least
    ``min_modules`` squared modules."""
    big = max(codes, key=lambda c: c.side)
    lv = levels(gray, big.quad)
    grid = Grid.of(big.quad, big.version, big.micro)
    if lv is None:
        return []
    pitch = big.side / (grid.n if grid is not None else 25)
    edges, gx, gy, _ = ink_label_edges(gray, lv)
    own = np.zeros(gray.shape, np.uint8)
    cv2.fillConvexPoly(own, np.round(big.quad).astype(np.int32), 1)
    side = big.quad[1] - big.quad[0]
    theta = float(np.arctan2(side[1], side[0]))
    phi = np.arctan2(gy, gx)
    win = max(7, int(4 * pitch))

    def density(m: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(m.astype(np.float32), -1, (win, win), borderType=cv2.BORDER_CONSTANT)

    field = np.ones(gray.shape, bool)
    for fam in (np.abs(np.cos(phi - theta)) >= 0.8, np.abs(np.sin(phi - theta)) >= 0.8):
        d = density(edges & fam)
        ref = float(np.median(d[own > 0]))
        if ref <= 0:
            return []
        field &= d >= min_density * ref
    # modules are solid ink a module wide, text's strokes are thin: as much ink per edge as the code's own
    ink = density(np.abs(gray.astype(np.float32) - lv[0]) < 0.3 * (lv[1] - lv[0]))
    per_edge = ink / np.maximum(density(edges), 1e-3)
    field &= per_edge >= 0.5 * float(np.median(per_edge[own > 0]))
    for c in codes:
        grown = np.zeros(gray.shape, np.uint8)
        cv2.fillConvexPoly(grown, np.round(_grow(c.quad, 1.35)).astype(np.int32), 1)
        field &= grown == 0
    # one code's field breaks up where its modules happen to run one way: join pieces a window apart
    joined = cv2.morphologyEx(field.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((win, win), np.uint8))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(joined)
    out = []
    for k in range(1, n):
        x, y, w, h, _ = stats[k]
        area = int((field & (lab == k)).sum())
        if area >= (min_modules * pitch) ** 2 / 4:
            pts = np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], np.float32)
            out.append(_order(pts))
    return out


def _overlapping(quads: Sequence[np.ndarray]) -> list[list[np.ndarray]]:
    """Quadrilaterals grouped by overlap: the patches that show one code."""
    parent = list(range(len(quads)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    hulls = [cv2.convexHull(q.astype(np.float32)) for q in quads]
    for i in range(len(quads)):
        for j in range(i):
            if cv2.intersectConvexConvex(hulls[i], hulls[j])[0] > 0:
                parent[root(i)] = root(j)
    groups: dict[int, list[np.ndarray]] = {}
    for i, q in enumerate(quads):
        groups.setdefault(root(i), []).append(q)
    return list(groups.values())


def _group_pitch(
    gray: np.ndarray, group: Sequence[np.ndarray], grid: Grid, exclude: np.ndarray
) -> float | None:
    """The module lattice's pitch of one partly hidden code, measured on its largest patch that shows one."""
    for q in sorted(group, key=lambda q: -cv2.contourArea(q.astype(np.float32))):
        pitch = lattice_pitch(gray, q, grid, exclude)
        if pitch is not None:
            return pitch
    return None


def _decoded_above(grid: Grid, c: Code, cfg: OcclusionConfig) -> bool:
    other = Grid.of(c.quad, c.version, c.micro)
    return other is not None and decoded_above(grid, c.quad, other.n, cfg)


def _fits_decoded(grid: Grid, c: Code, cfg: OcclusionConfig) -> bool:
    other = Grid.of(c.quad, c.version, c.micro)
    return other is not None and fits_code(grid, c.quad, other.n, cfg)


def _square(x: float, y: float, side: float) -> np.ndarray:
    h = side / 2
    return np.array([[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]], np.float32)


def _centre(q: np.ndarray) -> tuple[float, float]:
    c = q.mean(axis=0)
    return float(c[0]), float(c[1])


def _grow(q: np.ndarray, k: float) -> np.ndarray:
    c = q.mean(axis=0)
    return (c + (q - c) * k).astype(np.float32)


def _covers(code: np.ndarray, patch: np.ndarray, share: float = 0.6) -> bool:
    """The decoded code (grown by its quiet zone) covers at least ``share`` of the patch's area."""
    a = _grow(code, 1.3)
    b = patch.astype(np.float32)
    area_b = cv2.contourArea(b)
    if area_b <= 0:
        return True
    inter, _ = cv2.intersectConvexConvex(cv2.convexHull(a), cv2.convexHull(b))
    return float(inter) >= share * area_b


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


def deblur_kernels(gray: np.ndarray, lengths: Sequence[float], sigmas: Sequence[float]) -> list[np.ndarray]:
    """Blur kernels to undo on a patch: straight motion along the direction in which its gradients are
    weakest (motion blur flattens them along the motion; a code's own edges run both ways), one per length,
    then Gaussian defocus, one per sigma."""
    g = gray.astype(np.float32)
    gx, gy = cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1)
    jxx, jyy, jxy = float((gx * gx).sum()), float((gy * gy).sum()), float((gx * gy).sum())
    along = 0.5 * float(np.arctan2(2.0 * jxy, jxx - jyy)) + np.pi / 2.0  # least gradient energy
    out = []
    size = 2 * int(max(lengths, default=1.0) / 2 + 2) + 1
    for length in lengths:
        k = np.zeros((size, size), np.float32)
        c, dx, dy = size // 2, np.cos(along) * length / 2.0, np.sin(along) * length / 2.0
        p0, p1 = (round(c - dx), round(c - dy)), (round(c + dx), round(c + dy))
        cv2.line(k, p0, p1, 1.0, 1, cv2.LINE_AA)
        out.append(k / k.sum())
    for sigma in sigmas:
        g1 = cv2.getGaussianKernel(2 * int(3 * sigma) + 1, sigma)
        out.append((g1 @ g1.T).astype(np.float32))
    return out


def _wiener(spectrum: np.ndarray, shape: tuple[int, ...], k: np.ndarray, nsr: float) -> np.ndarray:
    """Wiener deconvolution of an image (given by its real FFT) by kernel ``k``, noise-to-signal ``nsr``."""
    h, w = shape[:2]
    psf = np.zeros((h, w), np.float32)
    psf[: k.shape[0], : k.shape[1]] = k
    psf = np.roll(psf, (-(k.shape[0] // 2), -(k.shape[1] // 2)), axis=(0, 1))
    otf = np.fft.rfft2(psf)
    out = np.fft.irfft2(spectrum * np.conj(otf) / (np.abs(otf) ** 2 + nsr), s=(h, w))
    return np.clip(out, 0, 255).astype(np.uint8)


def _sharpen(img: np.ndarray) -> np.ndarray:
    blur = cv2.GaussianBlur(img, (0, 0), 1.2)
    return cv2.addWeighted(img, 1.8, blur, -0.8, 0)
