"""The provenance registry's entries (hardware.sim.provenance reads them; docs/sim-provenance.md renders them).

Sources named here: the paper (its Methods, Results and supplementary sections S1-S10, figures by number, tables by
their captions); Intel's L515 specification (Intel RealSense LiDAR Camera L515 Datasheet, rev. 003, January 2021,
and the product page's summary of it); ATI's Gamma F/T specification (the Gamma transducer's calibrations
SI-32-2.5, SI-65-5 and SI-130-10; the paper does not say which one it used); ISO 216 (A-series paper sizes);
the CGPM's standard acceleration of gravity; the publications an entry names. Where there is none, the entry is an
assumption and says why it has its value.
"""

from __future__ import annotations

import ast
import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Required, TypedDict

_Kind = Literal["paper", "measurement", "datasheet", "derivation", "assumption"]


class Spec(TypedDict, total=False):
    """An entry without its name (hardware.sim.provenance.Entry)."""

    unit: Required[str]
    kind: Required[_Kind]
    source: Required[str]
    why: str
    cited: Any
    conflict: str | Callable[[Any], str]
    target: Any
    target_kind: _Kind
    no_perturb: str


NO_SOURCE = "none"
RENDER_ONLY = "the colour image only: neither the fast camera nor the oracle reads it"
NOT_SCALAR = "not a number that scales (a flag)"
SOFTWARE = "a software setting of the sim, not a physical constant"


def assume(
    unit: str,
    why: str,
    *,
    no_perturb: str = "",
    conflict: str | Callable[[Any], str] = "",
    source: str = NO_SOURCE,
) -> Spec:
    """An assumption: no source, why it has its value."""
    spec = Spec(unit=unit, kind="assumption", source=source, why=why)
    if no_perturb:
        spec["no_perturb"] = no_perturb
    if conflict:
        spec["conflict"] = conflict
    return spec


def sourced(unit: str, kind: _Kind, source: str, cited: Any, *, conflict: str = "") -> Spec:
    """A value with a source; ``cited`` is what the source gives."""
    spec = Spec(unit=unit, kind=kind, source=source, cited=cited)
    if conflict:
        spec["conflict"] = conflict
    return spec


@dataclass(frozen=True)
class FieldTable:
    """Per-field entries shared by the listed materials (or stacks) that have no entry of their own."""

    materials: tuple[str, ...]
    fields: dict[str, Spec]


# ---------------------------------------------------------------- materials

_MATERIALS = (
    "printer_paper",
    "coated_paper",
    "plastic_paper",
    "winter_fabric",
    "summer_fabric",
    "hotel_towel",
    "cloth",
    "baking_paper",
    "pancake_wrap",
    "plastic_bag",
)
_L515 = (
    "Intel's L515 specification (Intel RealSense LiDAR Camera L515 Datasheet, rev. 003, Jan. 2021) gives a depth "
    "accuracy of about 5 mm to 14 mm over its range on its reference target and nothing per material; Results A: "
    "coated and plastic paper's reflectivity and transparency make the depth noisy (qualitative)"
)

MATERIAL_FIELDS = FieldTable(
    _MATERIALS,
    {
        "per_layer_thickness": assume(
            "flag",
            "Table S6 gives ranges; a paper stack draws one value in it, a booklet's fabric swatches (different "
            "cloths) each draw their own",
            no_perturb=NOT_SCALAR,
        ),
        "bending_n_mm": assume(
            "N mm",
            "sets the lift resistance behind Fig. 7A's pattern (paper stiff, fabric limp); no bending rigidity is "
            "measured in the paper",
        ),
        "finger_friction": assume("1", "elastomer fingertip on the material; the paper measures no friction"),
        "interlayer_friction": assume(
            "1", "the material on itself; S3 describes friction only qualitatively (Fig. S2A)"
        ),
        "friction_cv": assume(
            "1", "per-layer spread of both frictions (Results A: 'significant variations')"
        ),
        "slippery_prob": assume("1", "share of exceptionally smooth interfaces (Fig. S2A, qualitative)"),
        "adhesion_prob": assume("1", "per grasp attempt; S3 gives a rate for the printed book only"),
        "compressibility": assume(
            "1/N", "stack compliance per mm of thickness; lets F/T see the layer count"
        ),
        "compress_max": assume(
            "1",
            "fraction of thickness lost to repeated grasps (Results, the soft hand's contribution: fabric layers 'compressed due to repeated grasping')",
        ),
        "compress_rate": assume("1/N", "per-grasp compression per N of contact force"),
        "edge_catch_mm": assume(
            "mm",
            "a contact this close to the edge presses several edges (Methods: 'too close ... multiple layers')",
        ),
        "slide_mm": assume(
            "mm",
            "how far the inflating tip slides; smooth pages need larger moves (Ablation studies: smooth pages need larger movements)",
        ),
        "curl_mm": assume("mm", "corner lift of a page above the stack's height (depth and touch see it)"),
        "fluff_mm": assume(
            "mm", "re-fluffing of fabric when layers fall back (position-based fabric failures)"
        ),
        "theta_opt_deg": assume(
            "deg", "hand tilt that best lets the thumb under the flap (Methods: theta's role)"
        ),
        "theta_gain": assume("1", "how much that tilt lowers the lift resistance (stiff paper gains most)"),
        "texture_amplitude": assume(
            "1",
            "surface texture's modulation of the contact pressure (Fig. 8F/G: the tactile responses differ between layers)",
        ),
        "texture_period_mm": assume("mm", "spatial period of the texture (weave, paper grain)"),
        "depth_noise_mm": assume("mm", "per-pixel depth noise on this surface", source=_L515),
        "depth_bias_mm": assume(
            "mm", "per-frame smooth depth error (multipath on glossy or clear surfaces)", source=_L515
        ),
        "depth_bias_mean_mm": assume("mm", "mean depth error: clear films read too deep", source=_L515),
        "density_g_cm3": assume(
            "g/cm^3",
            "apparent density; with Table S6's thickness it gives the layer's weight per area (the F/T's held "
            "weight, the second layer's sliding friction)",
        ),
        "color_bgr": assume(
            "BGR 0-255", "base colour, brighter than the support plane", no_perturb=RENDER_ONLY
        ),
        "ink_bgr": assume("BGR 0-255", "colour of printed page numbers and text", no_perturb=RENDER_ONLY),
        "gloss": assume("1", "specular band of coated and plastic surfaces", no_perturb=RENDER_ONLY),
    },
)
"""Material fields whose value is an assumption for every material, unless MATERIAL_ENTRIES says otherwise."""


def _winter_friction() -> float:
    from hardware.sim.materials import MATERIALS

    return MATERIALS["winter_fabric"].interlayer_friction


def _s3(row: str, cited: tuple[float, float]) -> Spec:
    lo, hi = cited
    text = f"{lo:g}" if lo == hi else f"{lo:g}-{hi:g}"
    return sourced(
        "mm",
        "paper",
        f"Table S6 ('Object thickness in experiments (mm)'; its LaTeX label is tab:s3): {row} {text} mm",
        cited,
    )


_PAPER_E = (
    "D = E t^3 / 12 per unit width, with the in-plane elastic modulus E of the sheet (printing papers about 2 to "
    "8 GPa between cross and machine direction: C. Fellers and B. Norman, Pappersteknik, KTH 1998; K. Niskanen "
    "(ed.), Paper Physics, 2nd ed., 2008) and Table S6's thickness t"
)
_PAPER_MU = (
    "paper on itself, static, as the horizontal- and inclined-plane methods measure it (ASTM D4917/D4918, "
    "TAPPI T 815/T 816; A. Johansson et al., Paper friction - influence of measurement conditions, Tappi J. "
    "81(5), 1998); values for printing papers are commonly 0.3 to 0.6, the exact value is not measured here"
)
_KES = (
    "1 gf cm^2/cm (the Kawabata KES-FB2 unit of bending rigidity) = 0.098 N mm; suiting fabrics are commonly "
    "reported at about 0.05 to 0.15 gf cm^2/cm (S. Kawabata, The Standardization and Analysis of Hand "
    "Evaluation, 2nd ed., Textile Machinery Society of Japan, 1980); the exact cloths of the paper are not measured"
)


def _grammage(grams: float, thickness_mm: float, what: str) -> Spec:
    return assume(
        "g/cm^3",
        f"{what}: {grams:g} g/m^2 at {thickness_mm:g} mm (Table S6) is {grams / thickness_mm / 1000:.2f} g/cm^3; "
        "the paper gives no grammage",
    )


_MECHANICS_ENTRIES: dict[tuple[str, str], Spec] = {
    ("printer_paper", "density_g_cm3"): assume(
        "g/cm^3",
        "the common office grade, 80 g/m^2 at about 0.10 mm caliper (grammage and caliper as ISO 536 and ISO 534 "
        "measure them; these are test methods, not a measurement of this paper, and the paper gives neither), "
        "i.e. 0.8 g/cm^3 at Table S6's thicker end; thinner sheets of the same furnish weigh less (areal density "
        "= density x thickness)",
    ),
    ("coated_paper", "density_g_cm3"): assume(
        "g/cm^3",
        "coated printing papers are denser than uncoated ones (about 1.0 to 1.3 g/cm^3, the coating's pigment); at "
        "Table S6's 0.05 mm that is a lightweight coated grade of about 60 g/m^2 (the former 115 g/m^2 implied "
        "2.3 g/cm^3, denser than any paper)",
    ),
    ("plastic_paper", "density_g_cm3"): assume(
        "g/cm^3",
        "synthetic (polymer) papers range from about 0.6 (voided polypropylene) to 1.4 g/cm^3 (polyester); "
        "0.9 is a polypropylene grade",
    ),
    ("winter_fabric", "density_g_cm3"): _grammage(320.0, 0.5, "a winter suiting of 320 g/m^2"),
    ("summer_fabric", "density_g_cm3"): _grammage(200.0, 0.3, "a summer suiting of 200 g/m^2"),
    ("hotel_towel", "density_g_cm3"): _grammage(450.0, 1.5, "a hotel towel of 450 g/m^2 (sold at 400-600)"),
    ("cloth", "density_g_cm3"): _grammage(160.0, 0.7, "a T-shirt jersey of 160 g/m^2 (sold at 140-200)"),
    ("baking_paper", "density_g_cm3"): assume(
        "g/cm^3",
        "greaseproof and siliconised papers are dense (about 1.0 to 1.2 g/cm^3); at Table S6's 0.025 mm about "
        "28 g/m^2 (the former 40 g/m^2 implied 1.6 g/cm^3)",
    ),
    ("pancake_wrap", "density_g_cm3"): assume("g/cm^3", "a cooked thin pancake, half the density of water"),
    ("plastic_bag", "density_g_cm3"): assume(
        "g/cm^3",
        "polyethylene, the film of carrier bags, is commonly 0.91 to 0.97 g/cm^3 (low to high density grades; "
        "ISO 1183 is the method that measures it); no measurement of the paper's bags is cited",
    ),
    ("printer_paper", "bending_n_mm"): sourced(
        "N mm",
        "derivation",
        f"{_PAPER_E}: E = 4 GPa, t = 0.075 mm (the middle of 0.05-0.10) gives 0.14 N mm",
        0.14,
    ),
    ("coated_paper", "bending_n_mm"): sourced(
        "N mm",
        "derivation",
        f"{_PAPER_E}: E = 5 GPa (coated, calendered), t = 0.05 mm gives 0.052 N mm",
        0.05,
    ),
    ("baking_paper", "bending_n_mm"): sourced(
        "N mm", "derivation", f"{_PAPER_E}: E = 5 GPa, t = 0.025 mm gives 0.0065 N mm", 0.007
    ),
    ("plastic_paper", "bending_n_mm"): assume(
        "N mm",
        "lift resistance of a stiff polymer sheet",
        conflict="E t^3 / 12 with a polypropylene film's E of about 2 GPa at 0.15 mm gives 0.56 N mm; the "
        "surrogate's flap law would then need more than the finger's 2 N to lift it, where the paper grasps it "
        "at 92 %; 0.30 (E = 1.1 GPa) kept until the flap law is checked against a measurement",
    ),
    ("winter_fabric", "bending_n_mm"): assume("N mm", f"0.12 gf cm^2/cm; {_KES}"),
    ("summer_fabric", "bending_n_mm"): assume("N mm", f"0.06 gf cm^2/cm, a lighter cloth; {_KES}"),
    ("cloth", "bending_n_mm"): assume(
        "N mm", f"a cotton jersey, about 0.05 gf cm^2/cm per ply (a folded T-shirt's plies add); {_KES}"
    ),
    ("printer_paper", "interlayer_friction"): assume("1", _PAPER_MU),
    ("hotel_towel", "interlayer_friction"): assume(
        "1",
        "terry on terry, unmeasured; 0.75 (0.85 before): at 0.85 the fingertip's 1.1 left some towels' layers "
        "without a press that moves the top one and not the next, and the oracle fell to 0.80 on one stack "
        "where the paper's policy reached 98 % (ltdom sim validate's oracle band, not a learning result)",
    ),
    ("printer_paper", "curl_mm"): assume(
        "mm",
        "corner lift of a page (x3 in a bound book: stacks.book.curl_scale); with the second layer's force "
        "balance in place the position-based policy met the book's 80 % (no-sensor table) only with 2.0 mm "
        "(1.2 mm gave 94 %); set by ltdom sim validate's no-sensor band, not by a learning result",
    ),
    ("printer_paper", "depth_bias_mm"): assume(
        "mm",
        "per-frame smooth depth error on a matte page: between fabric's 0.25-0.3 and the glossy papers' 1.5-1.8 "
        "(Results A: coated and plastic paper are the noisy ones); 0.8 mm, the value before it was raised for a "
        "learning outcome",
        source=_L515,
        conflict=lambda v: (
            "set to 1.5 mm so that depth alone cannot place the finger "
            "(docs/decisions/0009-sim-calibration.md): chosen for a learning outcome, not from a source"
            if v == 1.5
            else ""
        ),
    ),
}
"""Entries of the mechanics' physical properties (density, bending rigidity, friction) per material."""

MATERIAL_ENTRIES: dict[tuple[str, str], Spec] = {
    ("printer_paper", "thickness_mm"): _s3("printer paper", (0.05, 0.10)),
    ("coated_paper", "thickness_mm"): _s3("coated paper", (0.05, 0.05)),
    ("plastic_paper", "thickness_mm"): _s3("plastic paper", (0.15, 0.15)),
    ("winter_fabric", "thickness_mm"): _s3("winter suit fabric", (0.3, 0.7)),
    ("summer_fabric", "thickness_mm"): _s3("summer suit fabric", (0.2, 0.4)),
    ("hotel_towel", "thickness_mm"): _s3("hotel towel", (1.5, 1.5)),
    ("cloth", "thickness_mm"): _s3("cloth", (0.7, 0.7)),
    ("baking_paper", "thickness_mm"): _s3("baking paper", (0.025, 0.025)),
    ("pancake_wrap", "thickness_mm"): _s3("pancake wrap", (1.0, 1.0)),
    ("plastic_bag", "thickness_mm"): assume(
        "mm", "a thin film bag; S2 uses bags but Table S6 has no row for them"
    ),
    ("printer_paper", "adhesion_prob"): Spec(
        unit="1",
        kind="assumption",
        source="S3 (failure analysis): of 200 page flips of the printed book, 11 failed because pages stuck "
        "together; adhesion always makes a multi-layer grasp here, so 11/200 = 0.055 per attempt",
        why="per grasp attempt, lognormal per layer around it",
        target=11 / 200,
        target_kind="derivation",
    ),
    **_MECHANICS_ENTRIES,
    ("summer_fabric", "interlayer_friction"): assume(
        "1",
        "the material on itself; Results A: 'the layers of summer suit fabrics tended to stick together'",
        conflict=lambda v: (
            ""
            if v > _winter_friction()
            else "Results A says summer fabric's layers stick together, yet its value is not above winter fabric's"
        ),
    ),
}
"""Entries of one material's field (a Table S6 row, or a noted conflict with a source)."""

# ---------------------------------------------------------------- stacks

_STACKS = (
    "book",
    "printer_paper",
    "coated_paper",
    "plastic_paper",
    "winter_fabric",
    "summer_fabric",
    "towel",
    "tshirt",
    "bags",
    "hybrid_fabric",
    "pancakes",
)
_SIZE_WHY = "object size of this kind; S10 gives sizes for printer paper, towels and T-shirts only"
STACK_FIELDS = FieldTable(
    _STACKS,
    {
        "sizes_mm.small": assume("mm", _SIZE_WHY),
        "sizes_mm.medium": assume("mm", _SIZE_WHY),
        "sizes_mm.large": assume("mm", _SIZE_WHY),
        "layers": assume(
            "layers",
            "layers in a fresh stack; the paper gives no count",
            no_perturb="another layer count redraws every layer (other random draws), so no state would be paired",
        ),
        "plies": assume(
            "plies", "material plies per layer: a flat T-shirt or bag is two", no_perturb="an integer count"
        ),
        "misalign_mm": assume(
            "mm", "std of each layer's edge offset (loose sheets fan out, a book is bound)"
        ),
        "curl_scale": assume("1", "multiplies the material's corner curl (a bound book's pages lift)"),
    },
)


def _a_size(size: str, dims: tuple[float, float]) -> Spec:
    paper = {"small": "A6", "medium": "A4", "large": "A2"}[size]
    return sourced(
        "mm",
        "paper",
        f"S10, Table S5 ('Success rates (%) across different object sizes'): printer paper {paper}; {paper} is "
        f"{dims[0]:g} x {dims[1]:g} mm by ISO 216; S10: the medium size is the main text's objects",
        dims,
    )


def _towel(size: str, side: float) -> Spec:
    return sourced(
        "mm",
        "paper",
        f"S10, Table S5 ('Success rates (%) across different object sizes'): towel {side / 10:g}x{side / 10:g} cm ({size})",
        (side, side),
    )


STACK_ENTRIES: dict[str, Spec] = {
    "printer_paper.sizes_mm.small": _a_size("small", (105.0, 148.0)),
    "printer_paper.sizes_mm.medium": _a_size("medium", (210.0, 297.0)),
    "printer_paper.sizes_mm.large": _a_size("large", (420.0, 594.0)),
    "towel.sizes_mm.small": _towel("small", 150.0),
    "towel.sizes_mm.medium": _towel("medium", 300.0),
    "towel.sizes_mm.large": _towel("large", 450.0),
    "tshirt.sizes_mm.small": assume(
        "mm", "a folded XXS T-shirt (the S10 size table names the size, not its dimensions)"
    ),
    "tshirt.sizes_mm.medium": assume(
        "mm", "a folded S T-shirt (the S10 size table names the size, not its dimensions)"
    ),
    "tshirt.sizes_mm.large": assume(
        "mm", "a folded L T-shirt (the S10 size table names the size, not its dimensions)"
    ),
}
"""Entries of one stack's field (the sizes S10 gives)."""

# ---------------------------------------------------------------- module constants


def _tactile_grid() -> tuple[Any, Any]:
    """GRID_A, GRID_B as their derivation gives them from TACTILE_SPAN_MM and S5's 25 cells."""
    import numpy as np

    from hardware.sim import physics

    side = np.linspace(-physics.TACTILE_SPAN_MM / 2, physics.TACTILE_SPAN_MM / 2, 25)
    a, b = np.broadcast_arrays(side[:, None], side[None, :])
    return a, b


MODULE_ENTRIES: dict[str, Spec] = {
    "sim.materials.DISSIMILAR_FRICTION_FACTOR": assume(
        "1",
        "two different materials rub at this share of their self-frictions' geometric mean (S3: 'natural "
        "disparity in friction coefficients among different materials', qualitative)",
    ),
    "sim.stacks.SLIPPERY_FACTOR": assume(
        "1", "an exceptionally smooth interface keeps this share of its friction (Fig. S2A, qualitative)"
    ),
    "sim.physics.REACH_MM": assume(
        "mm", "how far the inflated index bends below its rest position, beyond the 3 mm standoff (Methods)"
    ),
    "sim.physics.KNUCKLE_MM": assume(
        "mm", "over-travel the soft finger absorbs before its rigid base touches"
    ),
    "sim.physics.THETA_LEVER_MM": assume("mm/rad", "drop of the index tip per radian of hand tilt"),
    "sim.physics.FINGER_FORCE_SAT_N": assume(
        "N",
        "where the finger's force saturates: Fig. 7B shows a narrow force band, its values are not in the text",
    ),
    "sim.physics.FINGER_FORCE_SCALE_MM": assume(
        "mm", "deflection over which the finger's force rises (tanh law)"
    ),
    "sim.physics.RIGID_N_MM": assume(
        "N/mm", "stiffness once the rigid base touches (a rigid gripper's response)"
    ),
    "sim.physics.SUPPORT_COMPLIANCE_MM_N": assume(
        "mm/N", "compliance of the support plane and the bottom layers"
    ),
    "sim.physics.PAD_ALPHA_MM": assume("mm", "fingertip pad length along alpha"),
    "sim.physics.PAD_BETA_MM": assume("mm", "fingertip pad width along beta"),
    "sim.physics.TACTILE_SPAN_MM": assume(
        "mm",
        "side of the fingertip area the 25x25 field samples; S4 shows the sensing area (Fig. S2D) without its size",
        no_perturb="only the touch field's geometry reads it (GRID_A/GRID_B are derived at import)",
    ),
    "sim.physics.BEND_FORCE": assume("N/(N mm)", "lift resistance per unit bending stiffness at R_REF_MM"),
    "sim.physics.R_REF_MM": assume("mm", "reference distance of the lift resistance law"),
    "sim.physics.BEND_EXP": assume("1", "lift resistance grows with the distance from the corner (Fig. 7A)"),
    "sim.physics.ASYM_GAIN": assume(
        "1", "extra resistance off the corner's bisector (Fig. 7A: diagonal is best)"
    ),
    "sim.physics.R_MIN_N": assume("N", "smallest lift resistance (the flap's weight and edge friction)"),
    "sim.physics.TILT_FRICTION_LOSS": assume(
        "1",
        "share of the lower interface's friction lost at 90 degrees of loosened tilt (Results B: 'friction "
        "between the object layers diminishes, and layers become fluffier', qualitative)",
    ),
    "sim.physics.TILT_RESISTANCE_LOSS": assume(
        "1",
        "share of the second layer's own resistance lost at 90 degrees of loosened tilt (Results B, qualitative)",
    ),
    "sim.physics.GRAVITY_M_S2": sourced(
        "m/s^2", "derivation", "standard acceleration of gravity, 9.80665 m/s^2 (CGPM 1901), rounded", 9.81
    ),
    "sim.physics.ADHESION_N": assume(
        "N",
        "bond of a stuck layer: far above any shear the finger transmits (Fig. S2B), so stuck means multi",
    ),
    "sim.physics.SOFT_N": assume(
        "N",
        "width of the force margins' logistic edges: outcome noise no sensor explains. 0.02 N since the "
        "second layer's hold is its own force balance (no hold gain): at 0.04 N a fabric's margins, about "
        "0.1 N, left even the oracle below the paper's per-object results (ltdom sim validate's oracle band, "
        "not a learning result)",
    ),
    "sim.physics.PATCH_HALF_MM": assume(
        "mm", "half-length of the contact patch at first touch (the tactile field's patch law)"
    ),
    "sim.physics.PATCH_GROWTH_MM": assume(
        "mm/sqrt(mm)",
        "growth of the patch's half-length with the finger's deflection (the tactile field's law)",
    ),
    "sim.physics.PATCH_REF_DEFLECTION_MM": sourced(
        "mm",
        "derivation",
        "the deflection at which the edge-catch zones are stated: FINGER_FORCE_SCALE_MM, the finger's force scale",
        3.0,
    ),
    "sim.physics.SOFT_MM": assume("mm", "width of the geometric margins' logistic edges"),
    "sim.physics.SIDE_CATCH_MM": assume("mm", "a pad this close to the side edge presses several side edges"),
    "sim.physics.THETA_MAX_DEG": assume("deg", "beyond this tilt the thumb rises over the flap"),
    "sim.physics.SLIDE_JITTER_MM": assume("mm", "std of the grasp slide's deviation from the slip's"),
    "sim.physics.TILT_CATCH_MM": assume(
        "mm", "extra edge-catch zone at 90 degrees tilt (S3: tilt gives multi-layer)"
    ),
    "sim.physics.CURL_DECAY_MM": assume("mm", "a page's corner lift decays over this length"),
    "sim.physics.SENSOR_TO_TIP_H": assume(
        "m",
        "index fingertip relative to the F/T origin in H (the hand's CAD, Fig. S3D, has no dimensions in the text)",
    ),
    "sim.physics.INFLATE_TORQUE_NM": assume("N m", "gravity torque change when a finger inflates"),
    "sim.physics.BODY_CLEARANCE_MM": assume(
        "mm",
        "height of the inflated finger's body above its pad's lowest point where the body would touch: the "
        "body meets a stack only once the pad has sunk this far into it (soft stacks, never paper); the hand's "
        "CAD (Fig. S3D) gives no dimensions. The mechanism is the paper's (Results, ablation studies: the F/T "
        "'reflects distributed contact forces and torques across the entire hand-object interface, "
        "particularly those not captured directly by the fingertips'), the value is not. Senses only: leave-one-material-out R^2 of the compliance from "
        "the F/T 0.14 at 0.5 mm, 0.26 at 0.25 mm, 0.03 at 0.75 mm (150 slips per object, "
        "ltdom.benchmarks.sim_validate_senses)",
        no_perturb="the F/T reading only; the oracle reads no sense",
    ),
    "sim.physics.BODY_LEVER_MM": assume(
        "mm",
        "where the finger body's contact acts behind the pad's centre: just beyond the tactile area's "
        "half-span (TACTILE_SPAN_MM / 2 = 10 mm), so the pad's field does not show it. Senses only: R^2 of the "
        "compliance from the F/T 0.14 at 12 mm, -0.02 at 6 mm, 0.28 at 18 mm (150 slips per object)",
        no_perturb="the F/T's moments only; the oracle reads no sense",
    ),
    "sim.physics.BODY_FINGER_COMPLIANCE_MM_N": assume(
        "mm/N",
        "the soft finger's own bending compliance where its body touches, in series with the stack under it: "
        "a cantilever's (a/L)^3 of the tip's initial compliance (FINGER_FORCE_SCALE_MM / FINGER_FORCE_SAT_N, "
        "1.5 mm/N) at a = L - BODY_LEVER_MM, for a finger of L = 90 mm (the paper gives no length): 0.98, "
        "rounded. Senses only: R^2 of the compliance from the F/T 0.14 at 1.0, 0.24 at 0.5, 0.08 at 1.5, "
        "0.38 with a rigid finger (0; 150 slips per object)",
        no_perturb="the F/T reading only; the oracle reads no sense",
    ),
    "sim.physics.SHEAR_PER_LOAD": assume(
        "1",
        "the elastomer's shear deformation per unit of normal deformation at equal traction; for an "
        "incompressible elastomer layer shear and normal compliance are of the same order (the paper does not "
        "give the sensor's). Senses only: R^2 of the finger friction from touch 0.42 at 1.5, 0.37 at 0.75, "
        "0.31 at 2.25 (100 slips per object)",
        no_perturb="the tactile field only; the oracle reads no sense",
    ),
    "sim.physics.GRID_A": sourced(
        "mm",
        "derivation",
        "25 cells (S5: the 25x25x3 field) evenly over +/-TACTILE_SPAN_MM/2 along alpha",
        lambda: _tactile_grid()[0],
    ),
    "sim.physics.GRID_B": sourced(
        "mm",
        "derivation",
        "25 cells (S5: the 25x25x3 field) evenly over +/-TACTILE_SPAN_MM/2 along beta",
        lambda: _tactile_grid()[1],
    ),
    "sim.world.LIFT_M": assume("m", "rise after which held layers count as lifted"),
    "sim.world.GRASP_CLOSE_S": assume("s", "simulated closing time (Results A: about 16 s per whole grasp)"),
    "sim.world.TURN_S": assume(
        "s", "simulated time to put a lifted layer aside (Results A: about 16 s per grasp)"
    ),
    "sim.world.RECYCLE_S": assume(
        "s", "simulated time of the recycling mechanism", no_perturb="simulated time only"
    ),
    "sim.world.SLIP_DIRECTION_TOL_DEG": assume(
        "deg", "numerical tolerance", no_perturb="a numerical tolerance"
    ),
    "sim.render.TEXELS_PER_MM": assume(
        "1/mm", "texture resolution of the colour image", no_perturb=RENDER_ONLY
    ),
    "sim.render.PAGE_DIGIT_MM": assume("mm", "height of printed page numbers", no_perturb=RENDER_ONLY),
    "sim.render.PAGE_NUMBER_INSET_MM": assume(
        "mm", "page number's inset from the right edge", no_perturb=RENDER_ONLY
    ),
    "sim.render.PAGE_NUMBER_DOWN_MM": assume(
        "mm", "page number's distance from the top edge", no_perturb=RENDER_ONLY
    ),
    "sim.render.QR_MODULE_MM": assume("mm", "QR module width on large layers", no_perturb=RENDER_ONLY),
    "sim.render.QR_MODULE_SMALL_MM": assume("mm", "QR module width on small layers", no_perturb=RENDER_ONLY),
    "sim.render.FLAP_MM": assume(
        "mm", "legs of a held layer's corner flap seen from above", no_perturb=RENDER_ONLY
    ),
    "sim.render.BACKGROUND_BGR": assume("BGR 0-255", "dark support plane", no_perturb=RENDER_ONLY),
    "sim.render.BACKGROUND_NOISE_MM": assume(
        "mm", "depth noise on the support plane", no_perturb="the slip pixel lies on the stack, not the plane"
    ),
    "sim.perception.SLIP_INSET_PX": assume(
        "px", "the slip pixel's inset from the corner, standing in for the slip network's choice (S6)"
    ),
    "sim.perception.FRAME_S": sourced(
        "s",
        "datasheet",
        "Intel's L515 specification (datasheet rev. 003): depth at 30 frames per second",
        1 / 30,
    ),
    "sim.identity.MAX_IDENTITY_CHARS": assume("chars", "longest identity string", no_perturb=SOFTWARE),
    "trial.SLIP_STANDOFF_MM": sourced(
        "mm",
        "paper",
        "Methods (observations via slip module): 'stopping at a standoff distance of 3 mm above the object's surface'",
        3.0,
    ),
    "trial.LIFT_MM": assume(
        "mm",
        "lift before the after-image",
        conflict="its docstring says 'paper, Methods', but the paper gives no lift height",
    ),
    "trial.CROP_PX": sourced(
        "px",
        "paper",
        "S5 and its Table S2 ('Dimensionality of observations'): the visual observation is a 40x40 depth crop around the slip point",
        40,
    ),
    "trial.HEIGHT_PX": assume(
        "px", "window read for the slip height alone (5x5 median)", no_perturb="a median window of the camera"
    ),
    "tactile.base.FIELD_SHAPE": sourced(
        "cells",
        "paper",
        "S5 and its Table S2 ('Dimensionality of observations'): touch is a 25x25x3 deformation field per fingertip",
        (25, 25, 3),
    ),
}
"""Entries of the UPPERCASE numeric module constants, by ``<module without hardware.>.<NAME>``."""

# ---------------------------------------------------------------- config defaults

CONFIG_ENTRIES: dict[str, Spec] = {
    "config.SimConfig.seed": assume("1", "default seed", no_perturb=SOFTWARE),
    "config.SimConfig.tilt_deg": sourced(
        "deg",
        "paper",
        "Methods: 'During training, the workspace inclination remains consistently at 0 degrees'",
        0.0,
    ),
    "config.SimConfig.wear": assume(
        "1",
        "how worn a stack starts (Results, the soft hand's contribution: fabric compresses with repeated grasping)",
    ),
    "config.SimConfig.corner_jitter_mm": assume("mm", "the stack's displacement after every grasp and reset"),
    "config.SimConfig.yaw_jitter_deg": assume(
        "deg", "the stack's in-plane rotation after every grasp and reset"
    ),
    "config.SimConfig.stack_yaw_deg": assume("deg", "nominal orientation", no_perturb="zero does not scale"),
    "config.SimConfig.corner_xy_m": assume("m", "where the stack's corner lies in view of the camera"),
    "config.SimConfig.camera_height_m": assume(
        "m",
        "camera above the plane; the L515's minimum range is about 0.25 m (Intel's L515 specification)",
    ),
    "config.SimConfig.camera_timeout_prob": assume("1", "fault injection, off", no_perturb=SOFTWARE),
    "config.SimConfig.ft_nan_prob": assume("1", "fault injection, off", no_perturb=SOFTWARE),
    "config.SimConfig.ft_stale_prob": assume("1", "fault injection, off", no_perturb=SOFTWARE),
    "config.SimConfig.tactile_stall_prob": assume("1", "fault injection, off", no_perturb=SOFTWARE),
    "config.SimConfig.time_scale": assume("1", "as fast as possible", no_perturb=SOFTWARE),
    "config.CameraConfig.fx": assume(
        "px",
        "focal length of the sim camera",
        no_perturb="a device config default (the cell builds its camera from it)",
        conflict="the L515's depth field of view, 70 x 55 degrees (Intel's L515 specification), gives about "
        "457 px at 640 px width (derivation: 320 / tan 35 degrees)",
    ),
    "config.CameraConfig.fy": assume(
        "px", "focal length of the sim camera", no_perturb="a device config default", conflict="see fx"
    ),
    "config.CameraConfig.cx": assume(
        "px", "principal point at the image centre", no_perturb="a device config default"
    ),
    "config.CameraConfig.cy": assume(
        "px", "principal point at the image centre", no_perturb="a device config default"
    ),
    "config.CameraConfig.width": sourced(
        "px", "paper", "S6: the slip network's input is resized to 640 x 480", 640
    ),
    "config.CameraConfig.height": sourced(
        "px", "paper", "S6: the slip network's input is resized to 640 x 480", 480
    ),
    "config.CameraConfig.timeout_s": assume("s", "capture timeout", no_perturb=SOFTWARE),
    "config.TactileConfig.max_age_s": assume("s", "a frame older than this is stale", no_perturb=SOFTWARE),
    "config.TactileConfig.smooth_cells": assume(
        "cells",
        "box filter after the deadband (docs/decisions/0005-tactile-deadband-and-smoothing.md)",
        no_perturb="conditions the observation only; the oracle does not read touch",
    ),
    "config.TactileConfig.deadband_mm": sourced(
        "mm",
        "derivation",
        "3 x the sim's tactile noise (inline.world.SimWorld.tactile.noise_mm, 0.005 mm)",
        3 * 0.005,
    ),
    "config.ForceTorqueConfig.max_age_s": assume(
        "s", "a sample older than this is stale", no_perturb=SOFTWARE
    ),
    "config.HandConfig.settle_s": sourced(
        "s",
        "paper",
        "Methods: the finger inflates and slips; 'After 1 second, we record sensory information'",
        1.0,
    ),
}
"""Entries of the sim's device configs' numeric defaults, by ``config.<Model>.<field>``."""

# ---------------------------------------------------------------- inline literals of the sensor models


@dataclass(frozen=True)
class Inline:
    """A literal inside a function of the sim's sensor models, named here because it is a sensor's noise or rate.

    ``present`` checks that the literal is still in that function, so an entry cannot outlive its value.
    """

    name: str
    value: float
    module: str
    function: str
    """``Class.method`` or ``function``."""
    literal: float
    """The number as written in the code (60 for ``1 / 60``)."""
    spec: Spec

    def present(self) -> bool:
        tree = ast.parse(inspect.getsource(importlib.import_module(self.module)))
        node: ast.AST = tree
        for part in self.function.split("."):
            found = [
                n
                for n in ast.iter_child_nodes(node)
                if isinstance(n, ast.FunctionDef | ast.ClassDef) and n.name == part
            ]
            if not found:
                return False
            node = found[0]
        return any(
            isinstance(n, ast.Constant)
            and isinstance(n.value, int | float)
            and not isinstance(n.value, bool)
            and float(n.value) == self.literal
            for n in ast.walk(node)
        )


_INLINE_WHY = "not perturbed: an inline literal (name it as a module constant to measure it)"
INLINE: tuple[Inline, ...] = (
    Inline(
        "inline.world.SimWorld.tactile.noise_mm",
        0.005,
        "hardware.sim.world",
        "SimWorld.tactile",
        0.005,
        assume(
            "mm",
            "per-cell std of the deformation field; the tactile sensor's resolution (S4, after its own "
            "reference) is not stated in the paper. Senses: the fingertip friction from touch 0.46 at 0.005 mm, "
            "0.26 at 0.0075 mm (150 slips per object; the deadband stays 0.015 mm)",
            no_perturb=_INLINE_WHY,
        ),
    ),
    Inline(
        "inline.world.SimWorld.wrench.force_noise_n",
        0.02,
        "hardware.sim.world",
        "SimWorld.wrench",
        0.02,
        assume(
            "N",
            "std of the F/T's force noise; ATI's Gamma resolution depends on its calibration (e.g. 1/160 N "
            "for Fx, Fy with SI-32-2.5), which the paper does not state, and resolution is not noise. Senses: "
            "the stack's compliance from the F/T (leave-one-material-out R^2, 150 slips per object) 0.14 at "
            "0.02 N, 0.30 at 0.01 N, -0.01 at 0.03 N",
            no_perturb=_INLINE_WHY,
        ),
    ),
    Inline(
        "inline.world.SimWorld.wrench.torque_noise_nm",
        0.001,
        "hardware.sim.world",
        "SimWorld.wrench",
        0.001,
        assume(
            "N m",
            "std of the F/T's torque noise (calibration unknown, as for the force). Senses: the compliance from "
            "the F/T 0.14 at 0.001 N m, 0.16 at 0.0005, 0.12 at 0.0015 (150 slips per object)",
            no_perturb=_INLINE_WHY,
        ),
    ),
    Inline(
        "inline.tactile.sim.SimTactile.read.frame_s",
        1 / 60,
        "hardware.tactile.sim",
        "SimTactile.read",
        60,
        assume(
            "s",
            "sim time of one tactile frame; the sensor's frame rate is not in the paper",
            no_perturb=_INLINE_WHY,
        ),
    ),
    Inline(
        "inline.tactile.sim.SimTactile.read.raw_gain",
        200.0,
        "hardware.tactile.sim",
        "SimTactile.read",
        200.0,
        assume("1/mm", "maps the field to the stand-in raw image", no_perturb=SOFTWARE),
    ),
    Inline(
        "inline.ft.sim.SimForceTorque.read.sample_s",
        0.002,
        "hardware.ft.sim",
        "SimForceTorque.read",
        0.002,
        assume("s", "sim time of one F/T read", no_perturb=SOFTWARE),
    ),
    Inline(
        "inline.camera.sim.SimCamera.capture.frame_s",
        1 / 30,
        "hardware.camera.sim",
        "SimCamera.capture",
        30,
        sourced(
            "s",
            "datasheet",
            "Intel's L515 specification (datasheet rev. 003): depth at 30 frames per second",
            1 / 30,
        ),
    ),
)
"""Inline literals of the sensor models, by ``inline.<module>.<function>.<what>``."""
