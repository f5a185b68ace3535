"""Pure surrogate physics of the soft hand on a stack: contact force, slip slide, grasp outcome, touch, wrench.

Not a finite-element model: closed-form margins whose constants (hardware.sim.materials and the module
constants below) make the paper's effects appear; docs/sim.md lists which constant reproduces which figure.
All functions broadcast over numpy arrays so that an oracle can score every action of a grid at once.
Lengths in mm, forces in N, angles in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hardware.sim.materials import Material

REACH_MM = 6.0
"""How far the inflated index bends its tip below the rest position (beyond the 3 mm slip standoff)."""
KNUCKLE_MM = 2.5
"""Over-travel the soft finger absorbs before its rigid base meets the surface (then force jumps)."""
THETA_LEVER_MM = 20.0
"""Drop of the index tip per radian of hand tilt theta (half the finger spacing)."""
FINGER_FORCE_SAT_N = 2.0
"""Force at which the pneumatic finger's bending saturates: the narrow band of Fig. 7B."""
FINGER_FORCE_SCALE_MM = 3.0
"""Deflection over which the soft finger's force rises (tanh law)."""
RIGID_N_MM = 25.0
"""Stiffness once the rigid base touches (what a rigid gripper would feel at once)."""
SUPPORT_COMPLIANCE_MM_N = 0.004
"""Compliance of the support plane and a few mm of the bottom layers."""
PAD_ALPHA_MM = 10.0
"""Fingertip pad length along alpha; a contact overhanging the edge by more than half touches nothing."""
PAD_BETA_MM = 10.0
"""Fingertip pad width along beta."""
PATCH_HALF_MM = 2.0
"""Half-length along alpha of the fingertip's contact patch at first touch."""
PATCH_GROWTH_MM = 1.8
"""Growth of that half-length per sqrt(mm) of finger deflection (the elastomer flattens as the finger bends
back; the tactile field's patch grows the same way)."""
PATCH_REF_DEFLECTION_MM = FINGER_FORCE_SCALE_MM
"""Deflection at which the edge-catch zones (edge_catch_mm) are stated: a harder press reaches them sooner."""
TACTILE_SPAN_MM = 20.0
"""Side of the square fingertip area sampled by the 25x25 deformation field."""
BEND_FORCE = 0.75
"""Lift resistance (N) of a flap per N mm of bending stiffness at R_REF_MM from the corner."""
R_REF_MM = 10.0
BEND_EXP = 1.5
"""Lift resistance grows with the distance of the contact from the corner to this power (Fig. 7A)."""
ASYM_GAIN = 1.0
"""Extra lift resistance off the corner's bisector: a corner turns diagonally with least energy (Fig. 7A)."""
R_MIN_N = 0.02
"""Smallest lift resistance (the flap's own weight and edge friction)."""
TILT_FRICTION_LOSS = 0.25
"""Fraction of the lower interface's friction lost at 90 degrees of loosened tilt (Results B: "friction between
the object layers diminishes, and layers become fluffier"); the amount is an assumption."""
TILT_RESISTANCE_LOSS = 0.7
"""Fraction of the second layer's own resistance lost at 90 degrees of loosened tilt (fluffed layers lift
apart); an assumption, like TILT_FRICTION_LOSS."""
GRAVITY_M_S2 = 9.81
ADHESION_N = 5.0
"""Bond of a stuck layer to the one below: far above any shear the finger transmits (Fig. S2B)."""
SOFT_N = 0.02
"""Width of the force margins' logistic edges: outcome noise no sensor explains."""
SOFT_MM = 0.7
"""Width of the geometric margins' logistic edges."""
SIDE_CATCH_MM = 3.0
"""A pad closer than this to the side edge presses the side edges of several layers."""
THETA_MAX_DEG = 8.0
"""Beyond this tilt the thumb rises over the lifted flap and closes on nothing."""
SLIDE_JITTER_MM = 0.3
"""Std of the grasp slide's deviation from the slip's (unforeseeable)."""
TILT_CATCH_MM = 3.0
"""Extra edge-catch zone at 90 degrees tilt: loosened layers fan out at the edge."""
CURL_DECAY_MM = 60.0
"""A layer's corner lift decays with the distance from its corner over this length."""
SENSOR_TO_TIP_H = np.array([-0.02, 0.0, 0.12])
"""Index fingertip relative to the F/T sensor origin, in H (metres; the sensor sits above, between the fingers)."""
INFLATE_TORQUE_NM = 0.004
"""Gravity torque change when a finger inflates and its mass moves; its split over axes follows the tilt."""
BODY_CLEARANCE_MM = 0.5
"""Height of the inflated finger's body above its pad's lowest point at BODY_LEVER_MM behind the pad: the
finger's body meets the stack only once the pad has sunk this far into it (a soft stack; never on paper)."""
BODY_FINGER_COMPLIANCE_MM_N = 1.0
"""The soft finger's own compliance where its body touches: pushed up there, the finger bends back, in series
with the stack under it (a cantilever's (a/L)^3 of the tip's initial 1.5 mm/N, a = L - BODY_LEVER_MM)."""
BODY_LEVER_MM = 12.0
"""Where the finger body's contact acts, behind the pad's centre along -alpha (outside the tactile area)."""
SHEAR_PER_LOAD = 1.5
"""Shear deformation of the elastomer per unit of normal deformation at equal traction (its shear to normal
compliance ratio): the tactile field's alpha channel is SHEAR_PER_LOAD x traction ratio x the gamma channel."""


def patch_reach_mm(deflection_mm: np.ndarray | float) -> np.ndarray:
    """How much nearer the edge ahead the patch's front is than at the reference deflection (mm).

    On incompressible paper the whole approach goes into the finger, whose patch grows towards the edge and
    presses the edges of the layers below (a multi-layer grasp); on a compliant stack the stack takes part of
    it: Fig. 7C's larger allowable offset on fabric.
    """
    d = np.maximum(np.asarray(deflection_mm, dtype=np.float64), 0.0)
    return PATCH_GROWTH_MM * (np.sqrt(d) - math.sqrt(PATCH_REF_DEFLECTION_MM))


def sigmoid(x: np.ndarray | float) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -60.0, 60.0)))


def finger_force_curve(deflection_mm: np.ndarray | float) -> np.ndarray:
    """Force of the soft finger bent back by deflection_mm: saturating, then rigid past the knuckle."""
    d = np.maximum(np.asarray(deflection_mm, dtype=np.float64), 0.0)
    soft = FINGER_FORCE_SAT_N * np.tanh(d / FINGER_FORCE_SCALE_MM)
    return soft + RIGID_N_MM * np.maximum(d - (REACH_MM + KNUCKLE_MM), 0.0)


def _curve_slope(d: np.ndarray) -> np.ndarray:
    c = np.cosh(np.clip(d / FINGER_FORCE_SCALE_MM, -30, 30))
    return FINGER_FORCE_SAT_N / FINGER_FORCE_SCALE_MM / c**2 + RIGID_N_MM * (d > REACH_MM + KNUCKLE_MM)


def contact_force(
    penetration_mm: np.ndarray | float, compliance_mm_n: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Normal force and finger deflection when the free tip would go penetration_mm into a compliant stack.

    The finger and the stack are springs in series: deflection + compliance * force = penetration.
    """
    pen = np.asarray(penetration_mm, dtype=np.float64)
    c = np.asarray(compliance_mm_n, dtype=np.float64)
    pos = np.maximum(pen, 0.0)
    x = pos / (1.0 + c * FINGER_FORCE_SAT_N / FINGER_FORCE_SCALE_MM)
    for _ in range(8):
        f = x + c * finger_force_curve(x) - pos
        x = np.clip(x - f / (1.0 + c * _curve_slope(x)), 0.0, pos)
    return finger_force_curve(x), x


SLIDE_ENGAGE_MM = 1.5
"""Finger deflection at which the inflating tip's slide is fully engaged (a lighter press slides less)."""
SLIDE_TILT_GAIN = 0.3
"""Extra slide at 90 degrees of tilt, as a share of the flat slide (gravity helps the tip along)."""


def slide_mm(
    mat: Material, finger_friction: np.ndarray | float, deflection_mm: np.ndarray | float, tilt_deg: float
) -> np.ndarray:
    """How far the inflating index tip slides along alpha: further on smoother layers, less on light contact."""
    engaged = np.clip(np.asarray(deflection_mm, dtype=np.float64) / SLIDE_ENGAGE_MM, 0.0, 1.0)
    lam = math.sin(math.radians(tilt_deg))
    return (
        mat.slide_mm
        * (mat.finger_friction / np.asarray(finger_friction))
        * engaged
        * (1.0 + SLIDE_TILT_GAIN * lam)
    )


@dataclass(frozen=True)
class TopState:
    """The hidden state that decides a grasp of the current top layer (an oracle may read it)."""

    mat: Material
    finger_friction: float
    under_friction: float
    """Interface between the top layer and the second one."""
    next_friction: float
    """Interface between the second and the third layer (or the support)."""
    stuck: bool
    bending_n_mm: float
    next_bending_n_mm: float
    """Bending rigidity of the second layer (its flap must buckle too if it moves with the top layer)."""
    next_weight_n_m2: float
    """Weight per area of the second layer (N/m2): the normal load of its flap's sliding friction."""
    compliance_mm_n: float
    tilt_deg: float
    loosening: float
    """Per-trial fluffing of the layers by gravity, 0..1 (only matters when tilted)."""
    remaining: int


@dataclass(frozen=True)
class GraspGeometry:
    """Where the index lands at the grasp: distances to the edge ahead and to the side edge, and its gap."""

    edge_mm: np.ndarray
    """Distance along alpha from the contact to the edge ahead (negative: the pad overhangs it)."""
    side_mm: np.ndarray
    """Distance along beta to the nearest side edge."""
    gap_mm: np.ndarray
    """Height of the resting index tip above the surface at the contact (negative: below it)."""
    theta_deg: np.ndarray
    on_stack: np.ndarray
    """False where the contact misses the stack entirely."""


FLAP_MIN_MM = 0.5
"""Smallest flap leg the lift resistance law takes (a contact on or past an edge still lifts a flap this long)."""
THETA_WIDTH_DEG = 2.5
"""Width of the tilt window around the material's best tilt (theta_opt_deg) in which the tilt lowers the lift
resistance (a Gaussian's scale)."""


def lift_resistance(
    st: TopState,
    edge_mm: np.ndarray,
    side_mm: np.ndarray,
    theta_deg: np.ndarray,
    bending_n_mm: float | None = None,
) -> np.ndarray:
    """Force a pushed layer needs to buckle its flap up to the thumb (grows away from the corner).

    ``bending_n_mm`` is the layer's bending rigidity (default: the top layer's); the second layer's flap has
    the same geometry as the top layer's, since both would be pushed at the same contact.
    """
    a = np.maximum(edge_mm, FLAP_MIN_MM)
    b = np.maximum(side_mm, FLAP_MIN_MM)
    r = np.hypot(a, b)
    asym = np.abs(a - b) / (a + b)
    m = st.mat
    d = st.bending_n_mm if bending_n_mm is None else bending_n_mm
    theta_help = 1.0 + m.theta_gain * np.exp(-(((theta_deg - m.theta_opt_deg) / THETA_WIDTH_DEG) ** 2))
    return R_MIN_N + BEND_FORCE * d * (r / R_REF_MM) ** BEND_EXP * (1.0 + ASYM_GAIN * asym) / theta_help


def second_layer_margin(st: TopState, force_n: np.ndarray, r2_n: np.ndarray, lam: float) -> np.ndarray:
    """How far the second layer is from moving with the top one (N; negative: it moves too).

    Force balance on the second layer with the same normal load N through every interface under the pad:
    as the finger's shear rises, the interface that yields first decides: the top one alone moves once the shear
    at its interface reaches the static mu_12 N, the pair once the interface below yields at mu_23 N plus the
    second layer's own resistance R2 (bending its flap with the top one's, sliding the flap's weight). The pair
    moves when mu_12 N > mu_23 N + R2: where mu_12 > mu_23 a press above N* = R2 / (mu_12 - mu_23) drags the
    second layer along (over-press), where mu_12 <= mu_23 no press does. An adhered pair moves together
    whatever the press.
    """
    mu_23 = st.next_friction * (1.0 - TILT_FRICTION_LOSS * lam)
    m2 = (mu_23 - st.under_friction) * force_n + r2_n * (1.0 - TILT_RESISTANCE_LOSS * lam)
    return m2 - (ADHESION_N if st.stuck else 0.0)


def over_press_force_n(st: TopState, r2_n: np.ndarray | float) -> np.ndarray:
    """N* = R2 / (mu_12 - mu_23) on a flat stack: the press above which the second layer follows (inf: none)."""
    diff = st.under_friction - st.next_friction
    r2 = np.asarray(r2_n, dtype=np.float64)
    return np.where(diff > 0.0, r2 / np.maximum(diff, 1e-12), np.inf)


def second_layer_resistance(
    st: TopState, edge_mm: np.ndarray, side_mm: np.ndarray, theta_deg: np.ndarray
) -> np.ndarray:
    """R2: the second layer's bending at the same flap geometry plus its flap's sliding friction (N).

    What moves with the top layer is the flap between the contact and the two edges (a x b); away from the
    pad only its own weight presses it onto the layer below.
    """
    bend = lift_resistance(st, edge_mm, side_mm, theta_deg, st.next_bending_n_mm)
    flap_m2 = np.maximum(edge_mm, 0.0) * np.maximum(side_mm, 0.0) / 1e6
    slide = st.next_friction * st.next_weight_n_m2 * flap_m2 * math.cos(math.radians(st.tilt_deg))
    return bend + slide


@dataclass(frozen=True)
class GraspOdds:
    """Probabilities of the three outcomes, and the contact force at the grasp."""

    p_zero: np.ndarray
    p_multi: np.ndarray
    force_n: np.ndarray

    @property
    def p_one(self) -> np.ndarray:
        return (1.0 - self.p_zero) * (1.0 - self.p_multi)


LOOSENING_BASE = 0.6
"""Share of a tilt's loosening (lam) that every trial has, whatever its draw of the per-trial fluffing."""
LOOSENING_GAIN = 0.8
"""Share of a tilt's loosening that grows with the per-trial fluffing (0..1): lam = sin(tilt) (base + gain x
fluffing)."""
THUMB_SOFT_DEG = 0.6
"""Width of the logistic edge at THETA_MAX_DEG beyond which the thumb rises over the flap."""
SIDE_CATCH_PROB = 0.7
"""Probability of a multi-layer grasp when the pad presses the side edges (within SIDE_CATCH_MM)."""
GRIND_SOFT_MM = 0.3
"""Width of the logistic edge at which the rigid base grinds the layers together (past the knuckle)."""
MULTI_LAYERS = 2
"""A multi-layer grasp holds two layers or more: the outcome a stack of one layer cannot have."""


def grasp_odds(st: TopState, g: GraspGeometry) -> GraspOdds:
    """Outcome probabilities from the contact geometry and the hidden state.

    0 layers: no contact, or finger friction minus the interface's cannot overcome the lift resistance
    (too little pressure, too far from the edge for stiff paper), or the hand tilts the thumb over the flap.
    2+ layers: the contact is within the edge-catch zone or over the side edge, the second layer's force
    balance lets it follow (second_layer_margin: an interface below it smoother than the pushed one and a
    press above N*, adhesion, or tilt loosening the stack), or the rigid base grinds.
    """
    m = st.mat
    lam = math.sin(math.radians(st.tilt_deg)) * (LOOSENING_BASE + LOOSENING_GAIN * st.loosening)
    pen = REACH_MM + THETA_LEVER_MM * np.sin(np.radians(g.theta_deg)) - g.gap_mm
    force, defl = contact_force(pen, st.compliance_mm_n)
    r_lift = lift_resistance(st, g.edge_mm, g.side_mm, g.theta_deg)
    m0 = (st.finger_friction - st.under_friction) * force - r_lift
    touching = g.on_stack & (pen > 0.0) & (g.edge_mm > -PAD_ALPHA_MM / 2) & (g.side_mm > -PAD_BETA_MM / 2)
    p_slide_off = np.where(touching, sigmoid(-m0 / SOFT_N), 1.0)
    p_thumb = sigmoid((g.theta_deg - THETA_MAX_DEG) / THUMB_SOFT_DEG)
    p_zero = 1.0 - (1.0 - p_slide_off) * (1.0 - p_thumb)

    r2 = second_layer_resistance(st, g.edge_mm, g.side_mm, g.theta_deg)
    p_drag = sigmoid(-second_layer_margin(st, force, r2, lam) / SOFT_N)
    catch = m.edge_catch_mm + TILT_CATCH_MM * lam
    p_edge = sigmoid((catch + patch_reach_mm(defl) - g.edge_mm) / SOFT_MM)
    p_side = SIDE_CATCH_PROB * sigmoid((SIDE_CATCH_MM - g.side_mm) / SOFT_MM)
    p_grind = sigmoid((defl - (REACH_MM + KNUCKLE_MM)) / GRIND_SOFT_MM)
    p_multi = 1.0 - (1.0 - p_drag) * (1.0 - p_edge) * (1.0 - p_side) * (1.0 - p_grind)
    if st.remaining < MULTI_LAYERS:
        p_multi = np.zeros_like(p_multi)
    return GraspOdds(p_zero, p_multi, force)


MULTI_PAIR_SHARE = 0.65
"""Share of the multi-layer grasps that hold exactly two layers."""
MULTI_TRIPLE_CUM = 0.9
"""Share of the multi-layer grasps that hold two or three layers (the rest hold four)."""
MULTI_MAX_EXTRA = 2
"""Layers a multi-layer grasp holds at most beyond MULTI_LAYERS."""


def sample_outcome(odds: GraspOdds, remaining: int, u: np.ndarray) -> int:
    """Layers held, from scalar odds and three uniforms."""
    if remaining <= 0 or u[0] < float(odds.p_zero):
        return 0
    if u[1] < float(odds.p_multi):
        extra = 0 if u[2] < MULTI_PAIR_SHARE else (1 if u[2] < MULTI_TRIPLE_CUM else MULTI_MAX_EXTRA)
        return min(remaining, MULTI_LAYERS + extra)
    return 1


# ---------------------------------------------------------------- touch and force during the slip

_A = np.linspace(-TACTILE_SPAN_MM / 2, TACTILE_SPAN_MM / 2, 25)[:, None]
_B = np.linspace(-TACTILE_SPAN_MM / 2, TACTILE_SPAN_MM / 2, 25)[None, :]
GRID_A, GRID_B = np.broadcast_arrays(_A, _B)
"""Tactile cell offsets from the contact centre along alpha (rows) and beta (columns), mm."""


def drag_friction(st: TopState, force_n: float, r_lift: float, r2: float = np.inf) -> tuple[float, bool]:
    """Friction the slip drag settles at, and whether the tip slid on the layer (else the layer moved with it).

    The layers move at the first interface that yields (second_layer_margin's force balance): the top layer
    alone at mu_12 + R1/N, the top two together at mu_23 + (R1 + R2)/N; so a slip pressed past N* shows the
    lower interface's friction in the drag.
    """
    if force_n <= 0.0:
        return 0.0, True
    carried = min(st.under_friction, st.next_friction + r2 / force_n) + r_lift / force_n
    if st.finger_friction <= carried:
        return st.finger_friction, True
    return carried, False


STICK_ROOT = 3.0
"""c/a = (1 - Q / (mu N))^(1 / STICK_ROOT): the cube root of Cattaneo and Mindlin's partial slip."""


def stick_share(mu_drag: float, mu_finger: float, slid: bool) -> float:
    """Share c/a of the contact patch that sticks to the layer while the pad transmits the drag.

    Cattaneo and Mindlin's partial slip (Johnson, Contact Mechanics, 1985, section 7.1): a contact under a
    shear Q below mu N sticks in a core of radius c = a (1 - Q / (mu N))^(1/3) and slips in the ring around it,
    where the traction is mu p. When the pad slides on the layer (``slid``) the whole patch slips (0); when the
    layer moves with the pad, Q / N is the drag and mu the pad's friction on the layer.
    """
    if slid or mu_finger <= 0.0:
        return 0.0
    return float(np.clip(1.0 - mu_drag / mu_finger, 0.0, 1.0) ** (1.0 / STICK_ROOT))


PATCH_HALF_W_MM = 3.0
"""Half-width along beta of the fingertip's contact patch at first touch."""
PATCH_GROWTH_W_MM = 0.8
"""Growth of that half-width per sqrt(mm) of finger deflection."""
GAMMA_PER_PRESSURE = 5.0
"""The elastomer's normal deformation (mm) per mean contact pressure (N / mm^2 of the patch's half-axes'
product): the field's gamma channel at the patch's centre is this x force / (half-length x half-width)."""
TEXTURE_SHEAR_SHARE = 0.5
"""Beta shear of the field per unit of texture-modulated load (the weave or grain deflects the pad sideways)."""
TILT_BETA_SHEAR_MM = 0.08
"""Beta shear of the field at 90 degrees of tilt per unit of the patch (gravity pulls the pad downhill)."""


def tactile_field(
    st: TopState,
    force_n: float,
    deflection_mm: float,
    on_layer: np.ndarray,
    phase0: float,
    direction: float,
    slid: bool,
    mu_drag: float,
    noise: np.ndarray,
) -> np.ndarray:
    """Deformation field (25, 25, 3) of the inflated index after its slide, in mm.

    The contact patch grows with the finger's deflection (contact depth), its load with the force; the texture
    modulates load and beta shear. The alpha shear is the traction field of partial slip (stick_share): the
    pad's friction times the pressure in the slipping ring, less inside the sticking core, so that the field's
    total is the drag and its shape the pad's own friction, whether the pad slid or carried the layer along.
    """
    field = noise.astype(np.float32, copy=True)
    if force_n <= 0.0:
        return field
    m = st.mat
    half_l = PATCH_HALF_MM + PATCH_GROWTH_MM * math.sqrt(deflection_mm)
    half_w = PATCH_HALF_W_MM + PATCH_GROWTH_W_MM * math.sqrt(deflection_mm)
    rho2 = (GRID_A / half_l) ** 2 + (GRID_B / half_w) ** 2
    patch = np.exp(-rho2) * on_layer
    phase = (2 * math.pi / m.texture_period_mm) * (
        GRID_A * math.cos(direction) + GRID_B * math.sin(direction)
    ) + phase0
    scale = GAMMA_PER_PRESSURE * force_n / (half_l * half_w)
    texture = 1.0 + m.texture_amplitude * np.sin(phase)
    load = scale * patch
    gamma = load * texture
    s = stick_share(mu_drag, st.finger_friction, slid)
    core = s * np.exp(-rho2 / s**2) * on_layer * scale * texture if s > 0.0 else 0.0
    traction = st.finger_friction * (gamma - core)
    lam = math.sin(math.radians(st.tilt_deg))
    field[..., 0] += (-SHEAR_PER_LOAD * traction).astype(np.float32)
    field[..., 1] += (
        TEXTURE_SHEAR_SHARE * m.texture_amplitude * load * np.cos(phase) + TILT_BETA_SHEAR_MM * lam * patch
    ).astype(np.float32)
    field[..., 2] += gamma.astype(np.float32)
    return field


PINCH_RATIO_MAX = 0.995
"""Largest share of FINGER_FORCE_SAT_N the pinch's force law is inverted at (atanh stays finite)."""
PINCH_WEIGHT_SHARE = 0.5
"""Share of the held layers' weight each of the two pinching pads holds."""


def pinch_field(force_n: float, weight_n: float, noise: np.ndarray) -> np.ndarray:
    """Deformation field (25, 25, 3) of a pad pinching a held layer, in mm (the index's and the thumb's alike).

    Both pads squeeze the layer with the finger's force at the grasp, centred on the pad, with the patch the
    tactile_field law gives at the deflection that force takes (the finger's force law inverted); once the
    layers hang from the pinch, each pad holds half their weight in shear along alpha, below its friction, so
    the whole patch sticks and the traction is uniform in proportion to the load.
    """
    field = noise.astype(np.float32, copy=True)
    if force_n <= 0.0:
        return field
    ratio = min(force_n / FINGER_FORCE_SAT_N, PINCH_RATIO_MAX)
    defl = FINGER_FORCE_SCALE_MM * math.atanh(ratio)
    half_l = PATCH_HALF_MM + PATCH_GROWTH_MM * math.sqrt(defl)
    half_w = PATCH_HALF_W_MM + PATCH_GROWTH_W_MM * math.sqrt(defl)
    load = (
        GAMMA_PER_PRESSURE
        * force_n
        / (half_l * half_w)
        * np.exp(-((GRID_A / half_l) ** 2) - (GRID_B / half_w) ** 2)
    )
    field[..., 0] += (-SHEAR_PER_LOAD * (PINCH_WEIGHT_SHARE * weight_n / force_n) * load).astype(np.float32)
    field[..., 2] += load.astype(np.float32)
    return field


TEXTURE_FORCE_SHARE = 0.25
"""Beta force on the hand per N of normal force and unit of texture amplitude (the texture's sideways push)."""
TILT_BETA_FORCE = 0.05
"""Beta force on the hand per N of normal force at 90 degrees of tilt (gravity pulls the pad downhill)."""
DRAG_FORCE_SHARE = 0.8
"""Share of the slip's drag (mu x N) the F/T sees along alpha (the rest goes into the finger's bending)."""


def slip_force_h(st: TopState, force_n: float, mu_drag: float, phase0: float, inflated: bool) -> np.ndarray:
    """(f_alpha, f_beta, f_gamma) on the hand from the index pad's contact during the slip, in H."""
    if force_n <= 0.0:
        return np.zeros(3)
    lam = math.sin(math.radians(st.tilt_deg))
    f_beta = (
        TEXTURE_FORCE_SHARE * st.mat.texture_amplitude * force_n * math.sin(phase0)
        + TILT_BETA_FORCE * lam * force_n
    )
    return np.array([-DRAG_FORCE_SHARE * mu_drag * force_n, f_beta, force_n])


def body_force_n(compliance_mm_n: float, pad_force_n: float) -> float:
    """Normal force of the finger body's contact behind the pad (N): zero until the pad has sunk
    BODY_CLEARANCE_MM into the stack, then the rest of that depth over two springs in series.

    The pad sinks compliance x force; the body, BODY_CLEARANCE_MM higher, meets the stack with the rest of that
    depth, shared by the stack under it and the finger's own bending there (BODY_FINGER_COMPLIANCE_MM_N), as
    contact_force shares the pad's. The body lies outside the tactile area: only the F/T feels it, which is how
    the F/T reads a soft stack. Its reaction on the pad's deflection is left out (a second-order coupling).
    """
    if compliance_mm_n <= 0.0 or pad_force_n <= 0.0:
        return 0.0
    overlap = max(compliance_mm_n * pad_force_n - BODY_CLEARANCE_MM, 0.0)
    return overlap / (compliance_mm_n + BODY_FINGER_COMPLIANCE_MM_N)


def slip_wrench(
    st: TopState, force_n: float, deflection_mm: float, slide: float, mu_drag: float, phase0: float
) -> np.ndarray:
    """(f, m) at the sensor during the slip, from the contacts where they are.

    The pad acts where the inflated tip rests: slid ``slide`` mm along alpha and reaching REACH_MM less its
    deflection beyond the rest position; the finger body's contact (body_force_n) acts BODY_LEVER_MM behind it.
    The moments are those of the actual contact geometry, so they tell where the pad came to rest and how much
    of the load the body took, which the pad's field does not show.
    """
    if force_n <= 0.0:
        return np.zeros(6)
    f_pad = slip_force_h(st, force_n, mu_drag, phase0, True)
    r_pad = SENSOR_TO_TIP_H + 1e-3 * np.array([slide, 0.0, REACH_MM - deflection_mm])
    f_body = np.array([0.0, 0.0, body_force_n(st.compliance_mm_n, force_n)])
    r_body = r_pad - 1e-3 * np.array([BODY_LEVER_MM, 0.0, 0.0])
    return np.concatenate([f_pad + f_body, np.cross(r_pad, f_pad) + np.cross(r_body, f_body)])


def wrench_from_force(force_h: np.ndarray) -> np.ndarray:
    """(f, m) at the sensor for a force acting at the index fingertip."""
    return np.concatenate([force_h, np.cross(SENSOR_TO_TIP_H, force_h)])


def inflation_torque(tilt_deg: float, fingers_inflated: int) -> np.ndarray:
    """Gravity torque change of inflated fingers in H: its split over m_alpha and m_beta follows the tilt."""
    t = math.radians(tilt_deg)
    return fingers_inflated * INFLATE_TORQUE_NM * np.array([0.0, 0.0, 0.0, math.sin(t), math.cos(t), 0.0])


__all__ = [
    "REACH_MM",
    "GraspGeometry",
    "GraspOdds",
    "TopState",
    "body_force_n",
    "contact_force",
    "grasp_odds",
    "lift_resistance",
    "over_press_force_n",
    "pinch_field",
    "sample_outcome",
    "second_layer_margin",
    "second_layer_resistance",
    "slide_mm",
    "slip_wrench",
    "stick_share",
    "tactile_field",
]
