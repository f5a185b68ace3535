"""Materials of the surrogate: one row per Table S6 entry plus plastic bags.

Physical properties first: thickness (Table S6), density (areal density = density x thickness), bending
rigidity, the fingertip's and the interlayer static friction, and adhesion per attempt; the rest are surrogate
parameters of the closed-form margins. Each value's source, or its mark as an assumption, is in the provenance
registry (hardware/sim/provenance.py, docs/sim-provenance.md); docs/sim.md maps each one to what it
reproduces. Units: mm, N, degrees, g/cm3; frictions are Coulomb coefficients.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

IdentityKind = Literal["page", "qr"]


@dataclass(frozen=True)
class Material:
    """Constants of one material; per-layer variation is drawn around them in hardware.sim.stacks."""

    name: str
    thickness_mm: tuple[float, float]
    """Table S6 range; a paper stack draws one value in it, a fabric booklet draws every layer in it."""
    per_layer_thickness: bool
    """True: each layer draws its own thickness in the range (swatches of a booklet); False: one per stack."""
    bending_n_mm: float
    """Bending rigidity per unit width (N mm = N m2/m x 1e3); the force to lift a flap (Fig. 7A patterns) and,
    for the second layer, part of what holds it back (hardware.sim.physics.second_layer_margin)."""
    finger_friction: float
    """Elastomer fingertip on this material."""
    interlayer_friction: float
    """Static coefficient of this material on itself (what an inclined-plane test measures)."""
    friction_cv: float
    """Per-layer coefficient of variation of both frictions."""
    slippery_prob: float
    """Chance that the interface under a layer is exceptionally smooth (x0.45): Fig. S2A failure."""
    adhesion_prob: float
    """Chance per grasp attempt that a layer sticks to the one below (Fig. S2B; printer paper: S3's 11
    adhesion failures in 200 flips)."""
    compressibility: float
    """Stack compliance, mm of compression per N per mm of stack thickness (F/T sees the layer count)."""
    compress_max: float
    """Fraction of its thickness a layer loses after many grasps (Table no-sensor: fabric 47%)."""
    compress_rate: float
    """Per-grasp compression gain per N of contact force."""
    edge_catch_mm: float
    """Contact closer than this to the edge ahead pushes several layer edges together (multi-layer)."""
    slide_mm: float
    """How far the inflating index tip slides along alpha before it sticks (smooth materials slide far)."""
    curl_mm: float
    """Std of the corner lift of a layer above the stack's mean height (pages curl; fabric lies flat)."""
    fluff_mm: float
    """Std of the stack top's height change each time layers are dropped back (fabric re-fluffs)."""
    theta_opt_deg: float
    """Hand tilt that best lets the thumb slide under the lifted flap."""
    theta_gain: float
    """How much that tilt lowers the lift resistance (stiff paper gains most)."""
    texture_amplitude: float
    """Relative modulation of the contact pressure by the surface texture (touch sees it)."""
    texture_period_mm: float
    """Spatial period of that texture."""
    depth_noise_mm: float
    """Per-pixel std of the depth camera on this surface (reflective/transparent surfaces are noisy)."""
    depth_bias_mm: float
    """Std of the per-frame, spatially smooth depth error (multipath on glossy or clear surfaces)."""
    depth_bias_mean_mm: float
    """Mean depth error: clear films read slightly too deep."""
    density_g_cm3: float
    """Apparent density; a layer's areal density is density x its thickness (F/T sees the held layers' weight,
    the second layer's weight sets its sliding friction away from the pad)."""
    color_bgr: tuple[int, int, int]
    """Base colour of the surface, BGR, always brighter than the dark support plane."""
    ink_bgr: tuple[int, int, int]
    """Colour of printed page numbers and body text."""
    identity: IdentityKind
    """How a layer of this material carries its identity: a printed page number or a QR code."""
    gloss: float = 0.0
    """Strength of a specular highlight band in the colour image (coated and plastic paper)."""

    @property
    def areal_density_g_m2(self) -> float:
        """Grammage at the middle of the thickness range (g/m2): density (g/cm3) x thickness (mm) x 1000."""
        return 1000.0 * self.density_g_cm3 * 0.5 * (self.thickness_mm[0] + self.thickness_mm[1])


MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        Material(
            name="printer_paper",
            thickness_mm=(0.05, 0.10),
            per_layer_thickness=False,
            bending_n_mm=0.14,
            finger_friction=0.90,
            interlayer_friction=0.35,
            friction_cv=0.08,
            slippery_prob=0.004,
            adhesion_prob=0.055,
            compressibility=0.002,
            compress_max=0.02,
            compress_rate=0.05,
            edge_catch_mm=2.5,
            slide_mm=4.0,
            curl_mm=2.0,
            fluff_mm=0.05,
            theta_opt_deg=3.0,
            theta_gain=0.5,
            texture_amplitude=0.05,
            texture_period_mm=8.0,
            depth_noise_mm=1.1,
            depth_bias_mm=0.8,
            depth_bias_mean_mm=0.0,
            density_g_cm3=0.8,
            color_bgr=(236, 240, 243),
            ink_bgr=(35, 35, 35),
            identity="page",
        ),
        Material(
            name="coated_paper",
            thickness_mm=(0.05, 0.05),
            per_layer_thickness=False,
            bending_n_mm=0.05,
            finger_friction=0.75,
            interlayer_friction=0.28,
            friction_cv=0.08,
            slippery_prob=0.01,
            adhesion_prob=0.012,
            compressibility=0.0015,
            compress_max=0.01,
            compress_rate=0.05,
            edge_catch_mm=2.5,
            slide_mm=4.8,
            curl_mm=0.6,
            fluff_mm=0.05,
            theta_opt_deg=3.0,
            theta_gain=0.5,
            texture_amplitude=0.02,
            texture_period_mm=10.0,
            depth_noise_mm=2.4,
            depth_bias_mm=1.5,
            depth_bias_mean_mm=0.0,
            density_g_cm3=1.2,
            color_bgr=(248, 248, 250),
            ink_bgr=(60, 30, 20),
            identity="page",
            gloss=0.6,
        ),
        Material(
            name="plastic_paper",
            thickness_mm=(0.15, 0.15),
            per_layer_thickness=False,
            bending_n_mm=0.30,
            finger_friction=0.65,
            interlayer_friction=0.30,
            friction_cv=0.08,
            slippery_prob=0.01,
            adhesion_prob=0.02,
            compressibility=0.001,
            compress_max=0.01,
            compress_rate=0.05,
            edge_catch_mm=2.5,
            slide_mm=5.2,
            curl_mm=0.5,
            fluff_mm=0.05,
            theta_opt_deg=3.5,
            theta_gain=0.5,
            texture_amplitude=0.02,
            texture_period_mm=12.0,
            depth_noise_mm=2.8,
            depth_bias_mm=1.8,
            depth_bias_mean_mm=0.4,
            density_g_cm3=0.9,
            color_bgr=(228, 236, 226),
            ink_bgr=(40, 40, 90),
            identity="page",
            gloss=0.8,
        ),
        Material(
            name="winter_fabric",
            thickness_mm=(0.3, 0.7),
            per_layer_thickness=True,
            bending_n_mm=0.012,
            finger_friction=1.00,
            interlayer_friction=0.60,
            friction_cv=0.07,
            slippery_prob=0.0,
            adhesion_prob=0.003,
            compressibility=0.12,
            compress_max=0.8,
            compress_rate=0.08,
            edge_catch_mm=10.0,
            slide_mm=1.5,
            curl_mm=0.1,
            fluff_mm=2.0,
            theta_opt_deg=1.0,
            theta_gain=0.15,
            texture_amplitude=0.5,
            texture_period_mm=2.0,
            depth_noise_mm=0.45,
            depth_bias_mm=0.25,
            depth_bias_mean_mm=0.0,
            density_g_cm3=0.64,
            color_bgr=(105, 80, 70),
            ink_bgr=(20, 20, 20),
            identity="qr",
        ),
        Material(
            name="summer_fabric",
            thickness_mm=(0.2, 0.4),
            per_layer_thickness=True,
            bending_n_mm=0.006,
            finger_friction=0.85,
            interlayer_friction=0.65,
            friction_cv=0.10,
            slippery_prob=0.03,
            adhesion_prob=0.05,
            compressibility=0.08,
            compress_max=0.30,
            compress_rate=0.08,
            edge_catch_mm=8.0,
            slide_mm=2.0,
            curl_mm=0.1,
            fluff_mm=0.8,
            theta_opt_deg=1.0,
            theta_gain=0.15,
            texture_amplitude=0.35,
            texture_period_mm=1.5,
            depth_noise_mm=0.5,
            depth_bias_mm=0.3,
            depth_bias_mean_mm=0.0,
            density_g_cm3=0.67,
            color_bgr=(170, 190, 200),
            ink_bgr=(20, 20, 20),
            identity="qr",
        ),
        Material(
            name="hotel_towel",
            thickness_mm=(1.5, 1.5),
            per_layer_thickness=False,
            bending_n_mm=0.02,
            finger_friction=1.10,
            interlayer_friction=0.75,
            friction_cv=0.06,
            slippery_prob=0.0,
            adhesion_prob=0.0,
            compressibility=0.20,
            compress_max=0.30,
            compress_rate=0.05,
            edge_catch_mm=6.0,
            slide_mm=1.0,
            curl_mm=0.2,
            fluff_mm=1.5,
            theta_opt_deg=1.0,
            theta_gain=0.1,
            texture_amplitude=0.9,
            texture_period_mm=3.0,
            depth_noise_mm=0.6,
            depth_bias_mm=0.3,
            depth_bias_mean_mm=0.0,
            density_g_cm3=0.3,
            color_bgr=(235, 235, 232),
            ink_bgr=(20, 20, 20),
            identity="qr",
        ),
        Material(
            name="cloth",
            thickness_mm=(0.7, 0.7),
            per_layer_thickness=False,
            bending_n_mm=0.005,
            finger_friction=0.95,
            interlayer_friction=0.55,
            friction_cv=0.10,
            slippery_prob=0.04,
            adhesion_prob=0.01,
            compressibility=0.15,
            compress_max=0.30,
            compress_rate=0.06,
            edge_catch_mm=9.0,
            slide_mm=1.6,
            curl_mm=0.2,
            fluff_mm=1.0,
            theta_opt_deg=1.0,
            theta_gain=0.15,
            texture_amplitude=0.3,
            texture_period_mm=1.0,
            depth_noise_mm=0.5,
            depth_bias_mm=0.3,
            depth_bias_mean_mm=0.0,
            density_g_cm3=0.23,
            color_bgr=(150, 120, 200),
            ink_bgr=(20, 20, 20),
            identity="qr",
        ),
        Material(
            name="baking_paper",
            thickness_mm=(0.025, 0.025),
            per_layer_thickness=False,
            bending_n_mm=0.007,
            finger_friction=0.45,
            interlayer_friction=0.20,
            friction_cv=0.08,
            slippery_prob=0.02,
            adhesion_prob=0.01,
            compressibility=0.001,
            compress_max=0.0,
            compress_rate=0.0,
            edge_catch_mm=2.5,
            slide_mm=6.0,
            curl_mm=0.6,
            fluff_mm=0.05,
            theta_opt_deg=3.0,
            theta_gain=0.4,
            texture_amplitude=0.02,
            texture_period_mm=10.0,
            depth_noise_mm=1.6,
            depth_bias_mm=1.0,
            depth_bias_mean_mm=0.2,
            density_g_cm3=1.1,
            color_bgr=(200, 228, 240),
            ink_bgr=(40, 40, 40),
            identity="page",
        ),
        Material(
            name="pancake_wrap",
            thickness_mm=(1.0, 1.0),
            per_layer_thickness=False,
            bending_n_mm=0.015,
            finger_friction=0.80,
            interlayer_friction=0.55,
            friction_cv=0.10,
            slippery_prob=0.0,
            adhesion_prob=0.03,
            compressibility=0.10,
            compress_max=0.10,
            compress_rate=0.05,
            edge_catch_mm=6.0,
            slide_mm=1.8,
            curl_mm=0.3,
            fluff_mm=0.3,
            theta_opt_deg=1.5,
            theta_gain=0.2,
            texture_amplitude=0.4,
            texture_period_mm=5.0,
            depth_noise_mm=0.6,
            depth_bias_mm=0.3,
            depth_bias_mean_mm=0.0,
            density_g_cm3=0.5,
            color_bgr=(140, 205, 232),
            ink_bgr=(30, 60, 90),
            identity="qr",
        ),
        Material(
            name="plastic_bag",
            thickness_mm=(0.02, 0.02),
            per_layer_thickness=False,
            bending_n_mm=0.001,
            finger_friction=0.55,
            interlayer_friction=0.35,
            friction_cv=0.10,
            slippery_prob=0.02,
            adhesion_prob=0.08,
            compressibility=0.002,
            compress_max=0.0,
            compress_rate=0.0,
            edge_catch_mm=4.0,
            slide_mm=5.0,
            curl_mm=0.8,
            fluff_mm=0.3,
            theta_opt_deg=2.0,
            theta_gain=0.2,
            texture_amplitude=0.03,
            texture_period_mm=15.0,
            depth_noise_mm=3.2,
            depth_bias_mm=2.0,
            depth_bias_mean_mm=0.6,
            density_g_cm3=0.95,
            color_bgr=(226, 228, 222),
            ink_bgr=(30, 30, 30),
            identity="qr",
            gloss=0.5,
        ),
    )
}

DISSIMILAR_FRICTION_FACTOR = 0.8
"""Interface of two different materials: geometric mean of their self-frictions times this (hybrids, S3)."""


def interface_friction(upper: Material, lower: Material) -> float:
    """Nominal friction between a layer and the one below it."""
    if upper.name == lower.name:
        return upper.interlayer_friction
    return DISSIMILAR_FRICTION_FACTOR * (upper.interlayer_friction * lower.interlayer_friction) ** 0.5


__all__ = ["MATERIALS", "IdentityKind", "Material", "interface_friction"]
