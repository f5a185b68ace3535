"""Stacks (the objects of the paper) and the per-layer variation that makes no two layers identical.

A stack is a repeating pattern of materials: books and paper stacks (page numbers), fabric booklets, towels,
T-shirts and bags (QR codes), and hybrids (fabric swatches separated by paper spec sheets; pancake wraps
separated by baking paper) whose identity kind alternates with the material of each layer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from hardware.sim.materials import MATERIALS, IdentityKind, Material, interface_friction

Size = Literal["small", "medium", "large"]
SLIPPERY_FACTOR = 0.45
"""An exceptionally smooth interface has this fraction of its nominal friction (Fig. S2A)."""


@dataclass(frozen=True)
class StackSpec:
    """One kind of object: layer materials (cycled from the top), default size and count, construction."""

    name: str
    pattern: tuple[str, ...]
    sizes_mm: dict[str, tuple[float, float]]
    """(width along the stack's x, height along its y) for small/medium/large (size table)."""
    layers: int
    plies: int = 1
    """Material plies per layer (a flat T-shirt or a bag is two)."""
    misalign_mm: float = 0.2
    """Std of each layer's edge offset from the stack's corner (loose sheets fan out; a book is bound)."""
    curl_scale: float = 1.0
    """Multiplies the material's corner curl (a bound book's pages lift at the free corner)."""
    description: str = ""

    def materials(self, n: int) -> list[Material]:
        return [MATERIALS[self.pattern[i % len(self.pattern)]] for i in range(n)]


_PAPER = {"small": (105.0, 148.0), "medium": (210.0, 297.0), "large": (420.0, 594.0)}  # A6, A4, A2
_TOWEL = {"small": (150.0, 150.0), "medium": (300.0, 300.0), "large": (450.0, 450.0)}
_SHIRT = {"small": (180.0, 250.0), "medium": (220.0, 300.0), "large": (260.0, 340.0)}  # XXS, S, L folded
_SWATCH = {"small": (140.0, 200.0), "medium": (200.0, 280.0), "large": (280.0, 400.0)}
_BAG = {"small": (180.0, 250.0), "medium": (250.0, 350.0), "large": (350.0, 450.0)}
_ROUND = {"small": (150.0, 150.0), "medium": (200.0, 200.0), "large": (260.0, 260.0)}

STACKS: dict[str, StackSpec] = {
    s.name: s
    for s in (
        StackSpec(
            "book",
            ("printer_paper",),
            _PAPER,
            50,
            curl_scale=3.0,
            description="printed book, pages bound at the spine",
        ),
        StackSpec(
            "printer_paper", ("printer_paper",), _PAPER, 50, misalign_mm=0.6, description="loose sheets"
        ),
        StackSpec("coated_paper", ("coated_paper",), _PAPER, 40, description="book of glossy coated paper"),
        StackSpec("plastic_paper", ("plastic_paper",), _PAPER, 30, description="book of plastic paper"),
        StackSpec(
            "winter_fabric", ("winter_fabric",), _SWATCH, 40, description="booklet of winter suit fabric"
        ),
        StackSpec(
            "summer_fabric", ("summer_fabric",), _SWATCH, 40, description="booklet of summer suit fabric"
        ),
        StackSpec("towel", ("hotel_towel",), _TOWEL, 10, misalign_mm=1.0, description="folded hotel towels"),
        StackSpec("tshirt", ("cloth",), _SHIRT, 8, plies=2, misalign_mm=1.5, description="folded T-shirts"),
        StackSpec(
            "bags", ("plastic_bag",), _BAG, 20, plies=2, misalign_mm=1.0, description="flat plastic bags"
        ),
        StackSpec(
            "hybrid_fabric",
            ("winter_fabric", "printer_paper"),
            _SWATCH,
            24,
            description="suit-shop booklet: fabric swatch, its paper spec sheet, next swatch, ...",
        ),
        StackSpec(
            "pancakes",
            ("pancake_wrap", "baking_paper"),
            _ROUND,
            20,
            misalign_mm=1.0,
            description="spring pancakes interleaved with baking paper (squares of the pancake's diameter)",
        ),
    )
}


@dataclass
class Layers:
    """Per-layer state as arrays (index 0 = the top of a full stack); mutable: fabric compresses."""

    material: list[Material]
    thickness0_mm: np.ndarray
    """Uncompressed thickness (what a pre-measured height profile assumes)."""
    compression: np.ndarray
    """Fraction of thickness lost to repeated grasping, 0..material.compress_max."""
    finger_friction: np.ndarray
    under_friction: np.ndarray
    """Friction of the interface below each layer (the last one rests on a base sheet of its material)."""
    adhesion_prob: np.ndarray
    """Chance per grasp attempt that this layer adheres to the one below (the pair parts again after it)."""
    bend_mult: np.ndarray
    curl_mm: np.ndarray
    offset_mm: np.ndarray
    """(n, 2) edge offset of each layer from the stack corner, stack frame."""
    texture_phase: np.ndarray
    texture_dir: np.ndarray
    color_bgr: np.ndarray
    """(n, 3) per-layer shade (swatches of a booklet differ)."""

    @property
    def n(self) -> int:
        return len(self.material)

    def thickness_mm(self) -> np.ndarray:
        return self.thickness0_mm * (1.0 - self.compression)

    def identity_kinds(self) -> list[IdentityKind]:
        return [m.identity for m in self.material]


# The bottom layer lies on a base sheet of its own material (a book's cover, a booklet's card), so it is
# graspable like the others and a stack always runs out and gets recycled.


THICKNESS_CV = 0.03
"""Per-layer spread (std over mean) of the thickness of a paper stack's sheets around the stack's own draw."""
DRAW_CLIP_SD = 2.5
"""Per-layer Gaussian draws (frictions, bending, shade) are clipped at this many standard deviations."""
ADHESION_LOG_SD = 0.5
"""Std of the log of a layer's adhesion probability around its material's (lognormal per layer)."""
ADHESION_LOG_SHIFT = ADHESION_LOG_SD**2 / 2
"""The lognormal's mean correction, sd^2 / 2, so that the layers' mean adhesion is the material's."""
WEAR_SPREAD_BASE = 0.6
"""A layer's starting compression is the stack's wear times (base + spread x a uniform draw) of its maximum."""
WEAR_SPREAD = 0.4
"""See WEAR_SPREAD_BASE: how much the starting compression varies between layers."""
SHADE_CV = 0.06
"""Per-layer spread of a layer's brightness (colour image only)."""
SHADE_NOISE_BGR = 6.0
"""Per-layer, per-channel std of a layer's colour (colour image only)."""
SWATCH_SHADE_LOW_BGR = -35.0
"""A booklet's swatches differ clearly in colour: each channel drawn uniformly in [low, high] of the base."""
SWATCH_SHADE_HIGH_BGR = 45.0
"""See SWATCH_SHADE_LOW_BGR."""
BENDING_LOG_SD = 0.1
"""Std of the log of a layer's bending rigidity around its material's (per-layer variation)."""
SHADE_MIN_BGR = 70.0
"""Darkest a layer's colour channel gets: brighter than the support plane (colour image only)."""
SHADE_MAX_BGR = 252.0
"""Brightest a layer's colour channel gets: below the 8-bit ceiling (colour image only)."""


def draw_layers(spec: StackSpec, n: int, rng: np.random.Generator, wear: float = 0.0) -> Layers:
    """Every layer's own thickness, frictions, adhesion, curl, edge offset, texture phase and shade."""
    mats = spec.materials(n)
    t0 = np.empty(n)
    stack_t: dict[str, float] = {}
    for i, m in enumerate(mats):
        lo, hi = m.thickness_mm
        if m.per_layer_thickness:
            t0[i] = rng.uniform(lo, hi)
        else:
            base = stack_t.setdefault(m.name, float(rng.uniform(lo, hi)))
            t0[i] = base * (1.0 + THICKNESS_CV * float(rng.standard_normal()))
    t0 *= spec.plies
    g = rng.standard_normal((n, 4)).clip(-DRAW_CLIP_SD, DRAW_CLIP_SD)
    cv = np.array([m.friction_cv for m in mats])
    mu_f = np.array([m.finger_friction for m in mats]) * (1.0 + cv * g[:, 0])
    nominal_under = np.array([interface_friction(mats[i], mats[min(i + 1, n - 1)]) for i in range(n)])
    under = nominal_under * (1.0 + cv * g[:, 1])
    slippery = rng.random(n) < np.array([m.slippery_prob for m in mats])
    slippery[-1] = False
    under = np.where(slippery, under * SLIPPERY_FACTOR, under)
    adhesion = np.array([m.adhesion_prob for m in mats]) * np.exp(
        ADHESION_LOG_SD * rng.standard_normal(n) - ADHESION_LOG_SHIFT
    )
    adhesion[-1] = 0.0
    cmax = np.array([m.compress_max for m in mats])
    compression = cmax * np.clip(wear * (WEAR_SPREAD_BASE + WEAR_SPREAD * rng.random(n)), 0.0, 1.0)
    curl = np.abs(rng.standard_normal(n)) * np.array([m.curl_mm for m in mats]) * spec.curl_scale
    offset = rng.standard_normal((n, 2)) * spec.misalign_mm
    base_rgb = np.array([m.color_bgr for m in mats], dtype=np.float64)
    shade = base_rgb * (1.0 + SHADE_CV * g[:, 3:4]) + rng.normal(0.0, SHADE_NOISE_BGR, (n, 3))
    for i, m in enumerate(mats):
        if m.per_layer_thickness:  # swatches of a booklet: clearly different colours
            shade[i] = np.array(m.color_bgr) + rng.uniform(SWATCH_SHADE_LOW_BGR, SWATCH_SHADE_HIGH_BGR, 3)
    return Layers(
        material=mats,
        thickness0_mm=t0,
        compression=compression,
        finger_friction=mu_f,
        under_friction=under,
        adhesion_prob=adhesion,
        bend_mult=np.exp(BENDING_LOG_SD * g[:, 2]),
        curl_mm=curl,
        offset_mm=offset,
        texture_phase=rng.uniform(0.0, 2 * np.pi, n),
        texture_dir=rng.uniform(0.0, np.pi, n),
        color_bgr=np.clip(shade, SHADE_MIN_BGR, SHADE_MAX_BGR),
    )


def stack_size(spec: StackSpec, size: Size) -> tuple[float, float]:
    return spec.sizes_mm[size]


__all__ = ["STACKS", "Layers", "Size", "StackSpec", "draw_layers", "stack_size"]
