"""Synthetic post-grasp camera frames for testing and benchmarking the readers.

Each frame shows the top of a stack after a grasp-and-lift, as the wrist camera sees it: a book page, a coated or
plastic sheet with body text (numbers in it as distractors) and its page number in a margin, or a fabric layer
carrying a QR code; the held layer and the soft fingers cover part of the view. The page lies tilted (perspective
up to 60 degrees), rotated and shifted; the camera adds blur, noise, glare, uneven light and JPEG artefacts.

The generator is independent of the simulated cell's renderer (hardware/sim) on purpose: the readers are tuned
on neither. Fonts: OpenCV's Hershey faces, Pillow's bundled face and any DejaVu faces the system has.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

FRAME_W, FRAME_H = 640, 480
MATERIALS = ("book", "coated_paper", "plastic_paper", "fabric_booklet", "hybrid")
LayerKind = Literal["page", "qr"]
Layout = Literal["footer_outer", "header_outer", "footer_center"]

_HERSHEY = (
    cv2.FONT_HERSHEY_SIMPLEX,
    cv2.FONT_HERSHEY_DUPLEX,
    cv2.FONT_HERSHEY_COMPLEX,
    cv2.FONT_HERSHEY_TRIPLEX,
    cv2.FONT_HERSHEY_PLAIN,
    cv2.FONT_HERSHEY_COMPLEX_SMALL,
)
_TTF_DIRS = (Path("/usr/share/fonts/truetype/dejavu"), Path("/usr/share/fonts/truetype"))
_WORDS = (
    "the of and to in is was for on that with as by at from it this be are which or an had not were but have "
    "layer page fabric stack robot finger grasp lift corner edge paper friction thin soft book chapter section "
    "results figure table method data trial sample material coated plastic surface measured value each after"
).split()


@dataclass(frozen=True)
class Frame:
    """One rendered post-grasp frame and what it truly shows."""

    image: np.ndarray  # (480, 640, 3) uint8 BGR
    truth: str  # identity of the layer now on top
    kind: LayerKind
    material: str
    tilt_deg: float
    region: (
        tuple[float, float, float, float] | None
    )  # the layout's region (normalised x0, y0, x1, y1), if any


@lru_cache(maxsize=1)
def _ttf_paths() -> tuple[str, ...]:
    found: list[str] = []
    for d in _TTF_DIRS:
        if d.is_dir():
            found += sorted(str(p) for p in d.glob("*.ttf") if "Math" not in p.name)
    return tuple(dict.fromkeys(found))


@lru_cache(maxsize=64)
def _pil_font(path: str | None, size: int):  # type: ignore[no-untyped-def]
    from PIL import ImageFont

    if path is None:
        return ImageFont.load_default(size=size)
    return ImageFont.truetype(path, size)


class _Pen:
    """Draws text with one randomly chosen face: a Hershey font or a TrueType face through Pillow."""

    def __init__(self, rng: np.random.Generator) -> None:
        ttf = _ttf_paths()
        choice = int(rng.integers(0, len(_HERSHEY) + len(ttf) + 1))
        self.hershey: int | None = None
        self.ttf: str | None = None
        self.pil = False
        if choice < len(_HERSHEY):
            self.hershey = _HERSHEY[choice] | (cv2.FONT_ITALIC if rng.random() < 0.15 else 0)
        else:
            self.pil = True
            self.ttf = None if choice == len(_HERSHEY) else ttf[choice - len(_HERSHEY) - 1]
        self.bold = bool(rng.random() < 0.3)

    def size(self, text: str, height_px: float) -> tuple[int, int]:
        """Width and height of ``text`` whose digits are ``height_px`` tall."""
        if self.hershey is not None:
            scale = self._scale(height_px)
            (w, h), _ = cv2.getTextSize(text, self.hershey, scale, self._thick(height_px))
            return int(w), int(h)
        font = _pil_font(self.ttf, self._pil_size(height_px))
        x0, y0, x1, y1 = font.getbbox(text)
        return int(x1 - x0), int(y1 - y0)

    def _scale(self, height_px: float) -> float:
        assert self.hershey is not None
        (_, h), _ = cv2.getTextSize("0", self.hershey, 1.0, 1)
        return height_px / max(h, 1)

    def _thick(self, height_px: float) -> int:
        return max(1, round(height_px / (9.0 if self.bold else 14.0)))

    def _pil_size(self, height_px: float) -> int:
        return max(6, round(height_px / 0.72))

    def draw(
        self, img: np.ndarray, text: str, x: int, y_base: int, height_px: float, ink: tuple[int, ...]
    ) -> None:
        """Draw ``text`` with its baseline at ``y_base``."""
        if self.hershey is not None:
            cv2.putText(
                img,
                text,
                (x, y_base),
                self.hershey,
                self._scale(height_px),
                ink,
                self._thick(height_px),
                cv2.LINE_AA,
            )
            return
        from PIL import Image, ImageDraw

        font = _pil_font(self.ttf, self._pil_size(height_px))
        w, h = self.size(text, height_px)
        pad = int(height_px)
        x0, y0 = max(0, x - pad), max(0, y_base - h - pad)
        x1, y1 = min(img.shape[1], x + w + pad), min(img.shape[0], y_base + pad)
        if x1 <= x0 or y1 <= y0:
            return
        patch = Image.fromarray(img[y0:y1, x0:x1])
        d = ImageDraw.Draw(patch)
        d.text(
            (x - x0, y_base - y0), text, font=font, fill=tuple(ink), anchor="ls", stroke_width=int(self.bold)
        )
        img[y0:y1, x0:x1] = np.asarray(patch)


def _body_line(rng: np.random.Generator, near: Sequence[str]) -> str:
    words: list[str] = []
    for _ in range(int(rng.integers(4, 11))):
        r = rng.random()
        if r < 0.12 and near:
            words.append(str(rng.choice(list(near))))  # a distractor that is one of the plausible identities
        elif r < 0.22:
            words.append(str(int(rng.integers(1, 400))))
        else:
            words.append(str(rng.choice(_WORDS)))
    return " ".join(words)


def page_canvas(
    identity: str,
    rng: np.random.Generator,
    *,
    layout: Layout,
    paper_bgr: tuple[int, int, int],
    ink_bgr: tuple[int, int, int],
    digit_px: float,
    distractors: Sequence[str] = (),
) -> tuple[np.ndarray, tuple[float, float]]:
    """A page corner region with body text and the page number; returns it and the number's centre (px)."""
    w, h = 760, 560
    img = np.empty((h, w, 3), np.uint8)
    img[:] = paper_bgr
    grain = rng.normal(0.0, 3.0, (h // 4, w // 4, 1))
    img[:] = np.clip(img + cv2.resize(grain, (w, h))[..., None], 0, 255).astype(np.uint8)
    pen_body = _Pen(rng)
    line_px = float(rng.uniform(0.55, 0.85)) * digit_px
    gap = line_px * float(rng.uniform(1.8, 2.3))
    margin = int(digit_px * 3.0)
    top = margin + (int(digit_px * 3) if layout == "header_outer" else 0)
    bottom = h - margin - (int(digit_px * 3) if layout != "header_outer" else 0)
    y = top + line_px
    while y < bottom:
        r = rng.random()
        if r < 0.08:  # a short line holding only a number: the hardest distractor for a free reader
            line = str(rng.choice(list(distractors))) if distractors else str(int(rng.integers(1, 99)))
        elif r < 0.14:
            line = ""
        else:
            line = _body_line(rng, distractors)
        if line:
            pen_body.draw(img, line, margin, int(y), line_px, ink_bgr)
        y += gap
    pen = _Pen(rng)
    tw, th = pen.size(identity, digit_px)
    if layout == "footer_outer":
        x, yb = w - margin - tw, h - margin // 2
    elif layout == "header_outer":
        x, yb = w - margin - tw, margin + th
    else:
        x, yb = (w - tw) // 2, h - margin // 2
    pen.draw(img, identity, x, yb, digit_px, ink_bgr)
    return img, (x + tw / 2.0, yb - th / 2.0)


def fabric_canvas(
    payload: str, rng: np.random.Generator, *, module_px: float
) -> tuple[np.ndarray, tuple[float, float]]:
    """A woven fabric layer with a QR code (on a sewn-in label or printed on the cloth); returns its centre."""
    import segno

    w, h = 760, 560
    base = np.array(rng.integers(40, 230, 3), dtype=np.float64)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    period = float(rng.uniform(2.0, 5.0))
    weave = 0.5 * (np.sin(xx * 2 * math.pi / period) * np.sin(yy * 2 * math.pi / period))
    tex = weave[..., None] * float(rng.uniform(8, 25)) + rng.normal(0.0, 6.0, (h, w, 1))
    img = np.clip(base + tex, 0, 255).astype(np.uint8)
    qr = segno.make_qr(payload, error=str(rng.choice(["m", "q", "h"])))
    mat = np.array(qr.matrix, dtype=np.uint8)  # 1 = dark module
    n = mat.shape[0]
    side = round(n * module_px)
    cx, cy = w * float(rng.uniform(0.4, 0.6)), h * float(rng.uniform(0.4, 0.6))
    x0, y0 = round(cx - side / 2), round(cy - side / 2)
    quiet = round(4 * module_px)
    dark_on_fabric = float(np.mean(base)) > 150 and rng.random() < 0.5
    if not dark_on_fabric:  # white label
        label = (int(rng.integers(215, 250)),) * 3
        cv2.rectangle(img, (x0 - quiet, y0 - quiet), (x0 + side + quiet, y0 + side + quiet), label, -1)
    modules = cv2.resize(mat * 255, (side, side), interpolation=cv2.INTER_NEAREST)
    ink = np.array(rng.integers(10, 50, 3), dtype=np.float64)
    roi = img[y0 : y0 + side, x0 : x0 + side].astype(np.float64)
    a = (modules.astype(np.float64) / 255.0)[..., None] * float(rng.uniform(0.8, 1.0))
    img[y0 : y0 + side, x0 : x0 + side] = np.clip(roi * (1 - a) + ink * a, 0, 255).astype(np.uint8)
    return img, (cx, cy)


def _homography(
    rng: np.random.Generator,
    tilt_deg: float,
    scale: float,
    src_centre: tuple[float, float],
    dst: tuple[float, float],
) -> np.ndarray:
    """Canvas -> frame: the layer plane tilted by ``tilt_deg`` about a random in-plane axis, seen by a pinhole."""
    f = 600.0
    rot = math.radians(float(rng.uniform(-15, 15)))
    axis = float(rng.uniform(0, math.pi))
    t = math.radians(tilt_deg)
    k = np.array([math.cos(axis), math.sin(axis), 0.0])
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    r_tilt = np.eye(3) + math.sin(t) * kx + (1 - math.cos(t)) * kx @ kx
    cz, sz = math.cos(rot), math.sin(rot)
    r = r_tilt @ np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    kmat = np.array([[f, 0, dst[0]], [0, f, dst[1]], [0, 0, 1]])
    # plane point (u, v) px about the identity's centre -> camera point scale*(u, v, 0) rotated, at depth f
    plane = np.column_stack([r[:, 0] * scale, r[:, 1] * scale, np.array([0.0, 0.0, f])])
    shift = np.array([[1, 0, -src_centre[0]], [0, 1, -src_centre[1]], [0, 0, 1]])
    return kmat @ plane @ shift


def _occlude(img: np.ndarray, rng: np.random.Generator, keep: tuple[float, float], keep_r: float) -> None:
    """The lifted layer and the two soft fingers, coming in from the grasp corner, sparing the identity."""
    h, w = img.shape[:2]
    corner = (w if rng.random() < 0.5 else 0, 0 if rng.random() < 0.7 else h)
    for _ in range(20):
        reach = float(rng.uniform(0.25, 0.55))
        pts = np.array(
            [
                corner,
                (abs(corner[0] - w * reach), corner[1]),
                (abs(corner[0] - w * reach * float(rng.uniform(0.3, 0.9))), abs(corner[1] - h * reach * 0.8)),
                (corner[0], abs(corner[1] - h * reach)),
            ],
            np.int32,
        )
        if cv2.pointPolygonTest(pts.reshape(-1, 1, 2), keep, True) < -keep_r:
            break
    else:
        return
    shadow: np.ndarray = np.zeros((h, w), np.float32)
    cv2.fillPoly(shadow, [pts + np.array([12, 12])], 1.0)
    shadow = cv2.GaussianBlur(shadow, (0, 0), 9)
    img[:] = np.clip(img * (1.0 - 0.35 * shadow[..., None]), 0, 255).astype(np.uint8)
    back = tuple(int(c) for c in rng.integers(150, 245, 3))
    cv2.fillPoly(img, [pts], back, cv2.LINE_AA)
    silicone = tuple(int(c) for c in rng.integers(170, 235, 1).repeat(3))
    tip = (int(pts[2][0]), int(pts[2][1]))
    for dx in (-28, 28):
        end = (tip[0] + dx, tip[1] + int(rng.integers(-10, 10)))
        cv2.line(img, (corner[0] + dx, corner[1]), end, silicone, int(rng.integers(18, 30)), cv2.LINE_AA)


def degrade(img: np.ndarray, rng: np.random.Generator, glare: float) -> np.ndarray:
    """Uneven light, specular glare, defocus or motion blur, sensor noise and JPEG compression."""
    h, w = img.shape[:2]
    out: np.ndarray = img.astype(np.float32)
    gx = np.linspace(-1, 1, w)[None, :] * float(rng.uniform(-0.25, 0.25))
    gy = np.linspace(-1, 1, h)[:, None] * float(rng.uniform(-0.25, 0.25))
    out *= (1.0 + gx + gy)[..., None] * float(rng.uniform(0.75, 1.15))
    if glare > 0:
        cx, cy = float(rng.uniform(0, w)), float(rng.uniform(0, h))
        sx, sy = float(rng.uniform(30, 120)), float(rng.uniform(20, 80))
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        blob = np.exp(-(((xx - cx) / sx) ** 2 + ((yy - cy) / sy) ** 2))
        out += (glare * 255.0 * blob)[..., None]
    out = np.clip(out, 0, 255)
    r = rng.random()
    if r < 0.55:
        out = cv2.GaussianBlur(out, (0, 0), float(rng.uniform(0.3, 1.3)))
    elif r < 0.7:
        k = int(rng.integers(3, 7))
        kern: np.ndarray = np.zeros((k, k), np.float32)
        kern[k // 2, :] = 1.0 / k
        m = cv2.getRotationMatrix2D((k / 2 - 0.5, k / 2 - 0.5), float(rng.uniform(0, 180)), 1.0)
        kern = cv2.warpAffine(kern, m, (k, k))
        out = cv2.filter2D(out, -1, (kern / max(float(kern.sum()), 1e-6)).astype(np.float32))
    out += rng.normal(0.0, float(rng.uniform(1.5, 7.0)), out.shape).astype(np.float32)
    out8 = np.clip(out, 0, 255).astype(np.uint8)
    ok, jpg = cv2.imencode(".jpg", out8, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(55, 95))])
    decoded = cv2.imdecode(jpg, cv2.IMREAD_COLOR) if ok else None
    return out8 if decoded is None else np.asarray(decoded)


def _paper(
    material: str, rng: np.random.Generator
) -> tuple[tuple[int, int, int], tuple[int, int, int], float]:
    """Paper colour, ink colour and glare strength of a paper-like material."""
    if material == "book":
        base = (int(rng.integers(200, 230)), int(rng.integers(225, 245)), int(rng.integers(235, 252)))
        return base, (int(rng.integers(15, 60)),) * 3, float(rng.uniform(0.0, 0.25))
    if material == "coated_paper":
        base = (int(rng.integers(235, 252)),) * 3
        return base, (int(rng.integers(10, 50)),) * 3, float(rng.uniform(0.2, 0.55))
    tint = rng.integers(180, 245, 3)
    ink = tuple(int(c) for c in rng.integers(0, 70, 3))
    return (int(tint[0]), int(tint[1]), int(tint[2])), (ink[0], ink[1], ink[2]), float(rng.uniform(0.15, 0.5))


#: Where each layout's page number lies in the post-grasp frame (normalised x0, y0, x1, y1): a stack's registry
#: entry carries this region, the reader looks only there.
LAYOUT_REGIONS: dict[str, tuple[float, float, float, float]] = {
    "footer_outer": (0.5, 0.5, 0.98, 0.98),
    "header_outer": (0.5, 0.02, 0.98, 0.5),
    "footer_center": (0.26, 0.52, 0.74, 0.98),
}


def _default_target(kind: LayerKind, layout: Layout, rng: np.random.Generator) -> tuple[float, float]:
    """Where the identity lands in the frame: the middle of its layout's region, give or take 40 px."""
    if kind == "qr":
        u, v = rng.uniform(0.3, 0.7), rng.uniform(0.35, 0.7)
        return FRAME_W * float(u), FRAME_H * float(v)
    x0, y0, x1, y1 = LAYOUT_REGIONS[layout]
    jit = rng.uniform(-40.0, 40.0, 2)
    return FRAME_W * (x0 + x1) / 2 + float(jit[0]), FRAME_H * (y0 + y1) / 2 + float(jit[1])


def render_frame(
    identity: str,
    kind: LayerKind,
    material: str,
    rng: np.random.Generator,
    *,
    tilt_deg: float,
    layout: Layout = "footer_outer",
    distractors: Sequence[str] = (),
    target: tuple[float, float] | None = None,
) -> Frame:
    """One post-grasp frame whose top layer carries ``identity``."""
    background = np.clip(
        np.array(rng.integers(50, 120, 3))[None, None, :] + rng.normal(0, 6, (FRAME_H, FRAME_W, 1)), 0, 255
    ).astype(np.uint8)
    dst = target or _default_target(kind, layout, rng)
    if kind == "qr":
        scale = float(rng.uniform(1.0, 1.5))
        module_px = float(rng.uniform(3.0, 6.0)) / scale  # 3 to 6 px a module in the frame, seen square on
        canvas, centre = fabric_canvas(identity, rng, module_px=module_px)
        glare = float(rng.uniform(0.0, 0.3))
        keep_r = 27 * module_px * scale
    else:
        paper, ink, glare = _paper(material, rng)
        digit_px = float(rng.uniform(16.0, 28.0))
        canvas, centre = page_canvas(
            identity,
            rng,
            layout=layout,
            paper_bgr=paper,
            ink_bgr=ink,
            digit_px=digit_px,
            distractors=distractors,
        )
        scale = float(rng.uniform(0.9, 1.3))
        keep_r = 3.0 * digit_px * scale
    hmat = _homography(rng, tilt_deg, scale, centre, dst)
    frame = cv2.warpPerspective(
        canvas, hmat, (FRAME_W, FRAME_H), dst=background.copy(), borderMode=cv2.BORDER_TRANSPARENT
    )
    _occlude(frame, rng, (float(dst[0]), float(dst[1])), keep_r)
    frame = degrade(frame, rng, glare)
    region = None if kind == "qr" else LAYOUT_REGIONS[layout]
    return Frame(frame, identity, kind, material, tilt_deg, region)
