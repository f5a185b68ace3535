"""Camera model of the sim: colour with page numbers and QR codes, depth with each material's noise.

The camera looks straight down at the support plane from camera_height (hand_eye of SimWorld). The top
layer is a textured rectangle in the stack frame (origin at its corner, x towards the right edge, y towards
the top edge, both negative on the layer), warped into the image by the plane's affine projection, so
page numbers and QR codes turn with the stack's in-plane orientation. Depth is distance along the optical
axis plus the surface's noise: a per-frame smooth bias (multipath on glossy and clear surfaces) and
per-pixel noise, both per material. The depth of a pixel window (the slip crop) is computed by the same
function as a full frame, so the fast mode that renders only windows sees the same noise model.

Identity marks (docs/sim.md, the contract with the reward service):
* page: the number ``str(index + 1)`` in ink, digits PAGE_DIGIT_MM tall (about 30 px at 0.4 m), centred
  PAGE_NUMBER_INSET_MM left of the right edge and min(PAGE_NUMBER_DOWN_MM, height - 20 mm) below the top
  edge: the lower right margin, far from the slip corner and from the fingers after the grasp;
* qr: a white label with a QR code (error level M, quiet zone 4 modules), modules QR_MODULE_MM wide (5 px
  at 0.4 m; QR_MODULE_SMALL_MM, 4.5 px, on layers narrower than 190 mm), centred at -min(0.55 width, 110 mm),
  -min(0.55 height, 125 mm).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import cv2
import numpy as np

from hardware.camera.base import Intrinsics
from hardware.sim.identity import qr_modules
from hardware.sim.materials import Material
from hardware.sim.physics import CURL_DECAY_MM

TEXELS_PER_MM = 2.0
PAGE_DIGIT_MM = 20.0
PAGE_NUMBER_INSET_MM = 30.0
PAGE_NUMBER_DOWN_MM = 150.0
QR_MODULE_MM = 3.4
QR_MODULE_SMALL_MM = 3.0
FLAP_MM = 55.0
"""Legs of the lifted corner flap of a held layer, seen from above."""
BACKGROUND_BGR = (28, 30, 32)
"""Dark support plane: every material is brighter, so a colour segmentation finds the stack."""
BACKGROUND_NOISE_MM = 0.5

# The colour image's printing and drawing (neither the fast camera nor the oracle reads them).
WORD_LETTERS_MIN = 2
"""Fewest letters of a word of the printed body text."""
WORD_LETTERS_END = 8
"""One more than the most letters of a word of the body text."""
WEAVE_MIN_AMPLITUDE = 0.1
"""Texture amplitude above which a weave, terry or crumb pattern is drawn."""
WEAVE_MIN_PERIOD_TX = 2.0
"""Shortest period of the drawn weave, texels."""
WEAVE_SHADE_BGR = 18.0
"""Grey levels of the weave's shading per unit of texture amplitude."""
GLOSS_SLOPE = 0.6
"""Slope of the specular band across the texture (columns per row)."""
GLOSS_OFFSET = 0.3
"""Where the specular band crosses the top edge, as a share of the texture's width."""
GLOSS_WIDTH = 0.08
"""Width of the specular band, as a share of the texture's width."""
GLOSS_SHADE_BGR = 30.0
"""Grey levels the specular band adds per unit of gloss."""
PAGE_NUMBER_BOTTOM_MM = 20.0
"""Least distance of the page number's centre from the bottom edge (on small pages)."""
TEXT_LINE_MM = 8.0
"""Line pitch of the body text."""
TEXT_TOP_MM = 22.0
"""First line of the body text below the top edge (a clear band for the slip corner)."""
TEXT_RIGHT_MARGIN_MM = 55.0
"""Clear margin of the body text from the right edge (the page number's column)."""
TEXT_BOTTOM_MM = 12
"""Last line of the body text above the bottom edge."""
TEXT_MIN_WIDTH_MM = 30
"""Narrowest text block worth printing."""
TEXT_LEFT_MM = 12
"""Left margin of the body text."""
TEXT_WORDS = 14
"""Words per line of the body text."""
DISTRACTOR_SHARE = 0.25
"""Share of body text lines carrying distractor numbers (years, figure numbers)."""
DISTRACTOR_END = 400
"""Distractor numbers at a line's start are drawn below this."""
FIGURE_END = 99
"""Figure numbers at a line's end are drawn below this."""
FIGURE_SUB_END = 9
"""And their sub-numbers below this."""
TEXT_FONT_SCALE = 0.4
"""OpenCV font scale of the body text (smaller than the page number)."""
DIGIT_FONT_PX = 22.0
"""Height of a digit at OpenCV font scale 1 (Hershey simplex), px: the page number's scale is its height over it."""
DIGIT_STROKE_TX = 1.6
"""Stroke width of the page number per texel per mm."""
DIGIT_STROKE_MIN_TX = 2
"""Thinnest stroke of the page number, texels."""
QR_SHARE = 0.55
"""The QR symbol's centre lies this share of the layer's width (height) from its right (top) edge ..."""
QR_MAX_X_MM = 110.0
"""... at most this far from the right edge ..."""
QR_MAX_Y_MM = 125.0
"""... and this far from the top edge."""
QR_LARGE_LAYER_MM = 190.0
"""Layers at least this large (both sides) carry the larger QR modules."""
QR_DARK = 15
"""Grey level of a dark QR module."""
QR_LIGHT = 245
"""Grey level of a light QR module."""
BACKGROUND_GRAIN = 6
"""Grey levels of the support plane's per-pixel grain, +/-."""
DEPTH_TILT_BIAS_SHARE = 0.5
"""A frame's depth bias tilts across the image by this share of the material's bias std, per image axis
(the rendered depth image only: the fast camera reads the window the trial asks for without it)."""
CURL_DRAW_DECAYS = 5.0
"""The curled corner is drawn within this many CURL_DECAY_MM of it (the rest is below a noise level)."""
TEXTURE_CACHE = 6
"""Layer textures kept rendered."""
PIXEL_CENTRE = 0.5
"""Texel centres lie half a texel in (OpenCV's pixel-centre convention)."""
HELD_LIFT_BELOW_M = 0.015
"""The held flap is drawn this far below the hand."""
HELD_SHADE = 0.8
"""The held flap is drawn at this share of its brightness (it is shaded by the hand)."""
FINGER_SPACING_M = 0.04
"""Distance between the two fingertips as drawn, along alpha."""
FINGER_HALF_ALPHA_M = 0.006
"""Half-length of a fingertip as drawn, along alpha."""
FINGER_HALF_BETA_M = 0.008
"""Half-width of a fingertip as drawn, along beta."""
FINGER_BGR = (60, 60, 64)
"""Colour of the drawn fingertips."""
SUBPIXEL_BITS = 4
"""Fractional bits of the polygons' pixel coordinates (OpenCV's fillPoly shift)."""
SUBPIXEL_SCALE = 16
"""2 ** SUBPIXEL_BITS."""
BOX_END_MARGIN_PX = 2
"""A clipped pixel box ends this far past its points' ceiling (one pixel of margin past the exclusive end)."""


@dataclass(frozen=True)
class LayerLook:
    """What the camera needs to know about one layer."""

    index: int
    material: Material
    color_bgr: tuple[int, int, int]
    identity: str
    kind: str
    size_mm: tuple[float, float]
    texture_seed: int


@dataclass(frozen=True)
class View:
    """The scene at capture time, in the sim's terms."""

    corner_xy_m: np.ndarray
    """Top layer's corner in the world (its edge offset included)."""
    yaw_deg: float
    """In-plane orientation of the stack."""
    top_mm: float
    """Height of the top surface above the plane."""
    curl_mm: float
    top: LayerLook | None
    """None: the stack is empty (the plane shows)."""
    held: LayerLook | None
    """A layer held above the stack (its corner flap occludes the corner region)."""
    hand_xy_m: np.ndarray | None
    """Index fingertip position when the hand is low over the stack with fingers closed."""
    hand_yaw_deg: float
    hand_z_m: float


def _body_text(rng: np.random.Generator, n: int) -> str:
    letters = "abcdefghijklmnopqrstuvwxyz"
    words = [
        "".join(rng.choice(list(letters), size=int(rng.integers(WORD_LETTERS_MIN, WORD_LETTERS_END))))
        for _ in range(n)
    ]
    return " ".join(words)


def layer_texture(look: LayerLook) -> np.ndarray:
    """The layer's printed face, TEXELS_PER_MM texels per mm, row 0 at the top edge, column 0 at the left."""
    w_mm, h_mm = look.size_mm
    tw, th = round(w_mm * TEXELS_PER_MM), round(h_mm * TEXELS_PER_MM)
    rng = np.random.default_rng(look.texture_seed)
    tex = np.empty((th, tw, 3), dtype=np.uint8)
    tex[:] = look.color_bgr
    m = look.material
    if m.texture_amplitude > WEAVE_MIN_AMPLITUDE:  # weave / terry / crumb pattern
        yy, xx = np.mgrid[0:th, 0:tw].astype(np.float32)
        period = max(m.texture_period_mm * TEXELS_PER_MM, WEAVE_MIN_PERIOD_TX)
        weave = np.sin(2 * np.pi * xx / period) * np.sin(2 * np.pi * yy / period)
        shade = (WEAVE_SHADE_BGR * m.texture_amplitude * weave)[..., None]
        tex = np.clip(tex.astype(np.float32) + shade, 0, 255).astype(np.uint8)
    ink = tuple(int(c) for c in m.ink_bgr)
    if look.kind == "page":
        _print_page(tex, look, rng, ink)
    else:
        _print_qr(tex, look)
    if m.gloss > 0.0:  # specular band of glossy and plastic surfaces
        xx = np.arange(tw, dtype=np.float32)[None, :]
        yy = np.arange(th, dtype=np.float32)[:, None]
        band = np.exp(-(((xx - GLOSS_SLOPE * yy - GLOSS_OFFSET * tw) / (GLOSS_WIDTH * tw)) ** 2))
        tex = np.clip(tex.astype(np.float32) + (GLOSS_SHADE_BGR * m.gloss * band)[..., None], 0, 255).astype(
            np.uint8
        )
    return tex


def _print_page(tex: np.ndarray, look: LayerLook, rng: np.random.Generator, ink: tuple[int, ...]) -> None:
    th, _tw = tex.shape[:2]
    w_mm, h_mm = look.size_mm
    k = TEXELS_PER_MM
    num_cx = (w_mm - PAGE_NUMBER_INSET_MM) * k
    num_cy = min(PAGE_NUMBER_DOWN_MM, h_mm - PAGE_NUMBER_BOTTOM_MM) * k
    # Body text in a block that keeps a clear top band and right margin (slip corner, page number);
    # some lines carry distractor numbers (years, figure numbers), smaller than the page number.
    line_h = TEXT_LINE_MM * k
    y = TEXT_TOP_MM * k
    block_right = int((w_mm - TEXT_RIGHT_MARGIN_MM) * k)
    while y < th - TEXT_BOTTOM_MM * k and block_right > TEXT_MIN_WIDTH_MM * k:
        text = _body_text(rng, TEXT_WORDS)
        if rng.random() < DISTRACTOR_SHARE:
            text = (
                f"{rng.integers(1, DISTRACTOR_END)} "
                + text
                + f" {rng.integers(1, FIGURE_END)}.{rng.integers(0, FIGURE_SUB_END)}"
            )
        cv2.putText(
            tex,
            text,
            (int(TEXT_LEFT_MM * k), int(y)),
            cv2.FONT_HERSHEY_SIMPLEX,
            TEXT_FONT_SCALE,
            ink,
            1,
            cv2.LINE_AA,
        )
        y += line_h
    tex[:, block_right:] = look.color_bgr
    assert num_cx > block_right, (num_cx, block_right)
    text = look.identity
    scale = PAGE_DIGIT_MM * k / DIGIT_FONT_PX
    thick = max(DIGIT_STROKE_MIN_TX, round(DIGIT_STROKE_TX * k))
    (tw_txt, th_txt), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    org = (int(num_cx - tw_txt / 2), int(num_cy + th_txt / 2))
    cv2.putText(tex, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, ink, thick, cv2.LINE_AA)


def qr_center_mm(size_mm: tuple[float, float]) -> tuple[float, float]:
    """QR centre in the stack frame (negative: left of the right edge, below the top edge)."""
    w_mm, h_mm = size_mm
    return -min(QR_SHARE * w_mm, QR_MAX_X_MM), -min(QR_SHARE * h_mm, QR_MAX_Y_MM)


def page_number_center_mm(size_mm: tuple[float, float]) -> tuple[float, float]:
    """Page-number centre in the stack frame."""
    return -PAGE_NUMBER_INSET_MM, -min(PAGE_NUMBER_DOWN_MM, size_mm[1] - PAGE_NUMBER_BOTTOM_MM)


def _print_qr(tex: np.ndarray, look: LayerLook) -> None:
    k = TEXELS_PER_MM
    w_mm, h_mm = look.size_mm
    mod_mm = QR_MODULE_MM if min(w_mm, h_mm) >= QR_LARGE_LAYER_MM else QR_MODULE_SMALL_MM
    mods = qr_modules(look.identity)
    n = mods.shape[0]
    side = round(n * mod_mm * k)
    img = cv2.resize(
        np.where(mods, QR_DARK, QR_LIGHT).astype(np.uint8), (side, side), interpolation=cv2.INTER_NEAREST
    )
    cx_mm, cy_mm = qr_center_mm(look.size_mm)
    cx, cy = (w_mm + cx_mm) * k, -cy_mm * k
    x0, y0 = round(cx - side / 2), round(cy - side / 2)
    x0, y0 = max(0, x0), max(0, y0)
    x1, y1 = min(tex.shape[1], x0 + side), min(tex.shape[0], y0 + side)
    tex[y0:y1, x0:x1] = img[: y1 - y0, : x1 - x0, None]


class Renderer:
    """Renders Views for one camera; caches layer textures and a noise buffer."""

    def __init__(self, intr: Intrinsics, camera_height_m: float, rng: np.random.Generator) -> None:
        self.intr = intr
        self.h_cam = camera_height_m
        self.rng = rng
        w, h = intr.width, intr.height
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        self.ray_x = (uu - intr.cx) / intr.fx
        self.ray_y = (vv - intr.cy) / intr.fy
        self.grad_u = (uu - intr.cx) / w
        self.grad_v = (vv - intr.cy) / h
        self.noise = rng.standard_normal((2 * h, 2 * w)).astype(np.float32)
        tex = rng.integers(-BACKGROUND_GRAIN, BACKGROUND_GRAIN + 1, size=(h, w, 1))
        self.background = np.clip(np.array(BACKGROUND_BGR) + tex, 0, 255).astype(np.uint8)
        self._tex: OrderedDict[tuple[int, int], np.ndarray] = OrderedDict()

    # -- geometry
    def _scale(self, height_m: float) -> float:
        return self.h_cam - height_m

    def pixel_to_stack_mm(
        self, rx: np.ndarray, ry: np.ndarray, view: View, height_m: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rays (normalised camera coordinates) hitting the plane at height_m, in the stack frame, mm."""
        s = self._scale(height_m)
        x = rx * s - view.corner_xy_m[0]
        y = -ry * s - view.corner_xy_m[1]
        c, sn = math.cos(math.radians(view.yaw_deg)), math.sin(math.radians(view.yaw_deg))
        return (c * x + sn * y) * 1000.0, (-sn * x + c * y) * 1000.0

    def stack_mm_to_pixel(self, xs: float, ys: float, view: View, height_m: float) -> tuple[float, float]:
        c, sn = math.cos(math.radians(view.yaw_deg)), math.sin(math.radians(view.yaw_deg))
        xw = view.corner_xy_m[0] + (c * xs - sn * ys) / 1000.0
        yw = view.corner_xy_m[1] + (sn * xs + c * ys) / 1000.0
        s = self._scale(height_m)
        return self.intr.cx + self.intr.fx * xw / s, self.intr.cy - self.intr.fy * yw / s

    # -- depth
    def _frame_bias(self, mat: Material | None) -> tuple[float, float, float, int, int]:
        r = self.rng
        if mat is None:
            b = (0.0, 0.0, 0.0)
        else:
            b = (
                mat.depth_bias_mean_mm + mat.depth_bias_mm * float(r.standard_normal()),
                DEPTH_TILT_BIAS_SHARE * mat.depth_bias_mm * float(r.standard_normal()),
                DEPTH_TILT_BIAS_SHARE * mat.depth_bias_mm * float(r.standard_normal()),
            )
        h, w = self.intr.height, self.intr.width
        return b[0], b[1], b[2], int(r.integers(0, h)), int(r.integers(0, w))

    def depth(self, view: View, window: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Depth (metres) of the whole frame, or of window (u0, v0, width, height), with a fresh frame's noise."""
        u0, v0, ww, wh = window if window is not None else (0, 0, self.intr.width, self.intr.height)
        mat = view.top.material if view.top is not None else None
        b0, b1, b2, nv, nu = self._frame_bias(mat)
        noise = self.noise[nv + v0 : nv + v0 + wh, nu + u0 : nu + u0 + ww]
        depth = np.full((wh, ww), self.h_cam, dtype=np.float32)
        std = np.full((wh, ww), BACKGROUND_NOISE_MM / 1000.0, dtype=np.float32)
        if view.top is not None and mat is not None:
            top_m = view.top_mm / 1000.0
            w_mm, h_mm = view.top.size_mm
            corners = [
                self.stack_mm_to_pixel(x, y, view, top_m)
                for x, y in ((0, 0), (-w_mm, 0), (-w_mm, -h_mm), (0, -h_mm))
            ]
            box = _clip_box(corners, (u0, v0, ww, wh))
            if box is not None:
                bu0, bv0, bu1, bv1 = box
                sl = (slice(bv0, bv1), slice(bu0, bu1))
                rx, ry = self.ray_x[sl], self.ray_y[sl]
                xs, ys = self.pixel_to_stack_mm(rx, ry, view, top_m)
                inside = (xs <= 0) & (xs >= -w_mm) & (ys <= 0) & (ys >= -h_mm)
                bias = (b0 + b1 * self.grad_u[sl] + b2 * self.grad_v[sl]) * np.float32(0.001)
                local = (slice(bv0 - v0, bv1 - v0), slice(bu0 - u0, bu1 - u0))
                depth[local] = np.where(inside, np.float32(self.h_cam - top_m) + bias, depth[local])
                std[local] = np.where(inside, np.float32(mat.depth_noise_mm / 1000.0), std[local])
                if view.curl_mm > 0.0:  # the curled corner, within ~5 decay lengths of it
                    cu, cv = corners[0]
                    reach = (
                        CURL_DRAW_DECAYS * CURL_DECAY_MM * self.intr.fx / 1000.0 / self._scale(top_m) * 1.0
                    )
                    cbox = _clip_box(
                        [(cu - reach, cv - reach), (cu + reach, cv + reach)], (bu0, bv0, bu1 - bu0, bv1 - bv0)
                    )
                    if cbox is not None:
                        cu0, cv0, cu1, cv1 = cbox
                        csl = (slice(cv0 - bv0, cv1 - bv0), slice(cu0 - bu0, cu1 - bu0))
                        curl = (
                            view.curl_mm * np.exp(-np.hypot(xs[csl], ys[csl]) / CURL_DECAY_MM) * inside[csl]
                        )
                        dl = (slice(cv0 - v0, cv1 - v0), slice(cu0 - u0, cu1 - u0))
                        depth[dl] -= (curl * 0.001).astype(np.float32)
        self._overlay_depth(depth, view, (u0, v0, ww, wh))
        return depth + noise * std

    # -- colour
    def texture(self, look: LayerLook) -> np.ndarray:
        key = (look.index, look.texture_seed)
        tex = self._tex.get(key)
        if tex is None:
            tex = layer_texture(look)
            self._tex[key] = tex
            if len(self._tex) > TEXTURE_CACHE:
                self._tex.popitem(last=False)
        else:
            self._tex.move_to_end(key)
        return tex

    def _affine(self, view: View, look: LayerLook, height_m: float) -> np.ndarray:
        """Texel (column, row) -> pixel (u, v) affine map for a layer lying at height_m."""
        w_mm, h_mm = look.size_mm
        k = TEXELS_PER_MM
        src, dst = [], []
        for col, row in ((0.0, 0.0), (w_mm * k, 0.0), (0.0, h_mm * k)):
            xs, ys = col / k - w_mm, -row / k
            src.append((col - PIXEL_CENTRE, row - PIXEL_CENTRE))
            dst.append(self.stack_mm_to_pixel(xs, ys, view, height_m))
        return np.asarray(
            cv2.getAffineTransform(np.array(src, dtype=np.float32), np.array(dst, dtype=np.float32))
        )

    def color(self, view: View) -> np.ndarray:
        frame = self.background.copy()
        size = (self.intr.width, self.intr.height)
        if view.top is not None:
            tex = self.texture(view.top)
            m = self._affine(view, view.top, view.top_mm / 1000.0)
            cv2.warpAffine(tex, m, size, dst=frame, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
        self._overlay_color(frame, view)
        return frame

    # -- the hand and the held layer (after the grasp)
    def _overlay_polys(self, view: View) -> list[tuple[np.ndarray, tuple[int, int, int], float]]:
        """Polygons (pixel coordinates) drawn over the stack: held flap, then fingers; with their heights."""
        out: list[tuple[np.ndarray, tuple[int, int, int], float]] = []
        if view.hand_xy_m is None:
            return out
        lift_m = view.hand_z_m
        if view.held is not None:
            h = lift_m - HELD_LIFT_BELOW_M
            pts = [(0.0, 0.0), (-FLAP_MM, 0.0), (0.0, -FLAP_MM)]
            poly = np.array([self.stack_mm_to_pixel(x, y, view, h) for x, y in pts])
            b, g, rr = (int(HELD_SHADE * c) for c in view.held.color_bgr)
            out.append((poly, (b, g, rr), h))
        a = math.radians(view.hand_yaw_deg)
        al, be = np.array([math.cos(a), math.sin(a)]), np.array([math.sin(a), -math.cos(a)])
        for tip in (view.hand_xy_m, view.hand_xy_m + FINGER_SPACING_M * al):
            corners = [
                tip + s_b * FINGER_HALF_BETA_M * be + s_a * FINGER_HALF_ALPHA_M * al
                for s_a, s_b in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
            s = self._scale(lift_m)
            poly = np.array(
                [
                    (self.intr.cx + self.intr.fx * c[0] / s, self.intr.cy - self.intr.fy * c[1] / s)
                    for c in corners
                ]
            )
            out.append((poly, FINGER_BGR, lift_m))
        return out

    def _overlay_color(self, frame: np.ndarray, view: View) -> None:
        for poly, bgr, _ in self._overlay_polys(view):
            cv2.fillPoly(
                frame,
                [np.round(poly * SUBPIXEL_SCALE).astype(np.int32)],
                bgr,
                lineType=cv2.LINE_AA,
                shift=SUBPIXEL_BITS,
            )

    def _overlay_depth(self, depth: np.ndarray, view: View, window: tuple[int, int, int, int]) -> None:
        u0, v0, ww, wh = window
        for poly, _, h in self._overlay_polys(view):
            mask = np.zeros((wh, ww), dtype=np.uint8)
            shifted = poly - np.array([u0, v0])
            cv2.fillPoly(
                mask,
                [np.round(shifted * SUBPIXEL_SCALE).astype(np.int32)],
                1,
                lineType=cv2.LINE_8,
                shift=SUBPIXEL_BITS,
            )
            depth[mask > 0] = np.float32(self.h_cam - h)


def _clip_box(
    pts: list[tuple[float, float]], window: tuple[int, int, int, int]
) -> tuple[int, int, int, int] | None:
    """Integer pixel box (u0, v0, u1, v1) covering pts, clipped to window (u0, v0, width, height)."""
    u0, v0, ww, wh = window
    us = [p[0] for p in pts]
    vs = [p[1] for p in pts]
    a0, b0 = max(u0, math.floor(min(us)) - 1), max(v0, math.floor(min(vs)) - 1)
    a1, b1 = (
        min(u0 + ww, math.ceil(max(us)) + BOX_END_MARGIN_PX),
        min(v0 + wh, math.ceil(max(vs)) + BOX_END_MARGIN_PX),
    )
    if a0 >= a1 or b0 >= b1:
        return None
    return a0, b0, a1, b1


__all__ = ["LayerLook", "Renderer", "View", "layer_texture", "page_number_center_mm", "qr_center_mm"]
