"""Entries of the sim's constants that were numbers written inside its formulas (hardware.sim.provenance reads
them beside provenance_entries' MODULE_ENTRIES; hardware.sim.provenance_literals keeps new ones from appearing).

Each was named with the value it had, so the sim computes what it computed before. Most are assumptions of the
surrogate's closed-form laws: their sensitivity is measured where the oracle's path reads them
(``ltdom sim provenance --sensitivity``), and marked not measured, with why, where only a sense, the colour
image or software reads them.
"""

from __future__ import annotations

from hardware.sim.provenance_entries import RENDER_ONLY, SOFTWARE, Spec, assume, sourced

SENSE_ONLY_TOUCH = "the tactile field only; the oracle reads no sense"
SENSE_ONLY_FT = "the F/T reading only; the oracle reads no sense"
DEPTH_RENDER_ONLY = (
    "the rendered depth image only: the fast camera and the oracle do not read it (render=True trials do)"
)
SIM_TIME = "simulated time only"
TILT0 = (
    " (the sensitivity runs at the training tilt, 0 degrees, where lam = 0 and this does nothing: its effect on "
    "tilted stacks is not measured)"
)
OUTCOME_ONLY = (
    " (it decides how many layers a failed grasp holds, not which action succeeds, so the oracle's cell does not "
    "move)"
)


def _adhesion_shift() -> float:
    from hardware.sim import stacks

    return stacks.ADHESION_LOG_SD**2 / 2


def _subpixel_scale() -> int:
    from hardware.sim import render

    return int(2**render.SUBPIXEL_BITS)


_PHYSICS: dict[str, Spec] = {
    "sim.physics.SLIDE_ENGAGE_MM": assume(
        "mm",
        "a light press (small deflection) slides the inflating tip less; full slide from this deflection on",
    ),
    "sim.physics.SLIDE_TILT_GAIN": assume(
        "1",
        "gravity along the tilted stack helps the tip slide (Results B: tilt changes the interactions)"
        + TILT0,
    ),
    "sim.physics.FLAP_MIN_MM": assume(
        "mm", "keeps the lift resistance law finite at and past an edge (a flap has some length)"
    ),
    "sim.physics.THETA_WIDTH_DEG": assume(
        "deg",
        "how narrow the tilt window is in which the hand's tilt helps the thumb under the flap (Methods: theta "
        "distributes the force between the fingers); of the order of the fine grid's 1 degree step (S5)",
    ),
    "sim.physics.LOOSENING_BASE": assume(
        "1", "a tilted stack always loosens somewhat (Results B: friction diminishes with tilt)" + TILT0
    ),
    "sim.physics.LOOSENING_GAIN": assume(
        "1", "and by a per-trial amount (gravity fluffs the layers differently each time)" + TILT0
    ),
    "sim.physics.THUMB_SOFT_DEG": assume(
        "deg", "how sharply the thumb misses the flap beyond THETA_MAX_DEG (a logistic edge's width)"
    ),
    "sim.physics.SIDE_CATCH_PROB": assume(
        "1",
        "a pad over the side edges presses them, but not always several layers (Methods: 'too close ... multiple "
        "layers' is about the edge ahead; the side edge is the surrogate's analogue)",
    ),
    "sim.physics.GRIND_SOFT_MM": assume(
        "mm", "how sharply the rigid base grinds once the knuckle's over-travel is used up"
    ),
    "sim.physics.MULTI_LAYERS": sourced(
        "layers",
        "derivation",
        "Results A: 'The success of each attempt is determined by whether the robot picks only a single "
        "layer/object': a failure that lifts layers lifts two or more",
        2,
    ),
    "sim.physics.MULTI_PAIR_SHARE": assume(
        "1",
        "how many layers a multi-layer grasp holds decides only the reported count (S3: multi-layer grasps, "
        "without a distribution)" + OUTCOME_ONLY,
    ),
    "sim.physics.MULTI_TRIPLE_CUM": assume(
        "1", "see MULTI_PAIR_SHARE: the rest of that distribution" + OUTCOME_ONLY
    ),
    "sim.physics.MULTI_MAX_EXTRA": assume(
        "layers", "see MULTI_PAIR_SHARE: a multi-layer grasp holds at most four layers" + OUTCOME_ONLY
    ),
    "sim.physics.STICK_ROOT": sourced(
        "1",
        "derivation",
        "Cattaneo-Mindlin partial slip of a Hertzian contact under a tangential load Q below mu N: stick radius "
        "c = a (1 - Q / (mu N))^(1/3) (K. L. Johnson, Contact Mechanics, Cambridge University Press, 1985, "
        "chapter 7)",
        3.0,
    ),
    "sim.physics.PATCH_HALF_W_MM": assume(
        "mm",
        "half-width of the contact patch at first touch: the pad (PAD_BETA_MM = 10 mm wide) meets the layer "
        "over part of its width",
        no_perturb=SENSE_ONLY_TOUCH,
    ),
    "sim.physics.PATCH_GROWTH_W_MM": assume(
        "mm/sqrt(mm)",
        "the patch widens less than it lengthens as the finger bends back (PATCH_GROWTH_MM along alpha)",
        no_perturb=SENSE_ONLY_TOUCH,
    ),
    "sim.physics.GAMMA_PER_PRESSURE": assume(
        "mm^3/N",
        "scale of the field's normal deformation (mm) per mean pressure; the paper gives neither the "
        "elastomer's modulus nor the field's units (S4)",
        no_perturb=SENSE_ONLY_TOUCH,
    ),
    "sim.physics.TEXTURE_SHEAR_SHARE": assume(
        "1",
        "the texture deflects the pad sideways as well as pressing it (Fig. 8F/G: the layers' tactile "
        "responses differ)",
        no_perturb=SENSE_ONLY_TOUCH,
    ),
    "sim.physics.TILT_BETA_SHEAR_MM": assume(
        "mm", "gravity pulls the pad downhill on a tilted stack", no_perturb=SENSE_ONLY_TOUCH
    ),
    "sim.physics.PINCH_RATIO_MAX": assume(
        "1",
        "a numerical guard: the finger's tanh force law is inverted at most this close to saturation",
        no_perturb=SENSE_ONLY_TOUCH,
    ),
    "sim.physics.PINCH_WEIGHT_SHARE": sourced(
        "1",
        "derivation",
        "two pads pinch the hanging layers symmetrically, so each holds half their weight in shear",
        0.5,
    ),
    "sim.physics.TEXTURE_FORCE_SHARE": assume(
        "1",
        "the texture's sideways push as the F/T sees it (Fig. 8D/E: f_beta varies by layer)",
        no_perturb=SENSE_ONLY_FT,
    ),
    "sim.physics.TILT_BETA_FORCE": assume(
        "1", "gravity's downhill pull on the pad as the F/T sees it", no_perturb=SENSE_ONLY_FT
    ),
    "sim.physics.DRAG_FORCE_SHARE": assume(
        "1",
        "part of the slip's drag goes into the soft finger's bending rather than to the wrist (Fig. 8D/E: "
        "f_alpha parallel to the slip direction)",
        no_perturb=SENSE_ONLY_FT,
    ),
}

_WORLD: dict[str, Spec] = {
    "sim.world.LOOSENING_START": assume(
        "1",
        "a placeholder: the world's first episode draws its own fluffing before any trial",
        no_perturb="never read: the first episode overwrites it at construction",
    ),
    "sim.world.COMPRESSED_COMPLIANCE_LOSS": assume(
        "1",
        "flattened fabric is stiffer (Results, the soft hand's contribution: layers 'compressed due to repeated "
        "grasping'); the amount is not measured",
    ),
    "sim.world.TOP_FLOOR_SHARE": assume(
        "1", "a numerical floor: a negative fluff draw cannot put the top below half the bottom layer"
    ),
    "sim.world.RESET_COMPRESSION_KEEP": assume(
        "1", "compressed fabric recovers a little while the recycler restores the stack"
    ),
    "sim.world.LAST_LAYER_NEXT_FRICTION": assume(
        "1",
        "a stand-in where there is no second layer (the last layer on its base sheet): large, so that no press "
        "drags a layer that does not exist",
    ),
    "sim.world.ARM_SETTLE_S": assume("s", "simulated time per arm move", no_perturb=SIM_TIME),
    "sim.world.ARM_SPEED_M_S": assume("m/s", "simulated arm travel speed", no_perturb=SIM_TIME),
    "sim.world.COMPRESS_NEXT_SHARE": assume(
        "1", "the layer under the pad's layer is pressed too, less (the load spreads through the top one)"
    ),
    "sim.world.ORACLE_COARSE_MARGIN": assume(
        "1",
        "the oracle keeps to the fine space unless the coarse one is clearly better (a near-tie rule of the "
        "benchmark's upper bound, not physics)",
    ),
}

_STACKS: dict[str, Spec] = {
    "sim.stacks.THICKNESS_CV": assume(
        "1",
        "sheets of one paper stack differ slightly in caliper (Table S6, label tab:s3, gives the range over "
        "stacks, not the spread within one)",
    ),
    "sim.stacks.DRAW_CLIP_SD": assume(
        "sd", "keeps per-layer draws physical (no negative friction): a numerical bound on the Gaussian tails"
    ),
    "sim.stacks.ADHESION_LOG_SD": assume(
        "1", "pages differ in how strongly they stick (S3: ink, printing, van der Waals forces)"
    ),
    "sim.stacks.ADHESION_LOG_SHIFT": sourced(
        "1",
        "derivation",
        "the mean of exp(s Z - s^2 / 2) for a standard normal Z is 1: s^2 / 2 with s = ADHESION_LOG_SD",
        _adhesion_shift,
    ),
    "sim.stacks.WEAR_SPREAD_BASE": assume("1", "layers of a worn stack are worn unevenly"),
    "sim.stacks.WEAR_SPREAD": assume("1", "see WEAR_SPREAD_BASE"),
    "sim.stacks.SHADE_CV": assume("1", "layers differ slightly in brightness", no_perturb=RENDER_ONLY),
    "sim.stacks.SHADE_NOISE_BGR": assume(
        "BGR 0-255", "layers differ slightly in colour", no_perturb=RENDER_ONLY
    ),
    "sim.stacks.SWATCH_SHADE_LOW_BGR": assume(
        "BGR 0-255",
        "a booklet's swatches are different cloths, clearly different colours",
        no_perturb=RENDER_ONLY,
    ),
    "sim.stacks.SWATCH_SHADE_HIGH_BGR": assume(
        "BGR 0-255", "see SWATCH_SHADE_LOW_BGR", no_perturb=RENDER_ONLY
    ),
    "sim.stacks.BENDING_LOG_SD": assume("1", "layers of one material differ a little in bending rigidity"),
    "sim.stacks.SHADE_MIN_BGR": assume(
        "BGR 0-255",
        "every layer stays brighter than the support plane (BACKGROUND_BGR)",
        no_perturb=RENDER_ONLY,
    ),
    "sim.stacks.SHADE_MAX_BGR": assume("BGR 0-255", "below the 8-bit ceiling", no_perturb=RENDER_ONLY),
}


def _render(unit: str, why: str) -> Spec:
    return assume(unit, why, no_perturb=RENDER_ONLY)


_RENDER: dict[str, Spec] = {
    "sim.render.WORD_LETTERS_MIN": _render("letters", "body text words look like words"),
    "sim.render.WORD_LETTERS_END": _render("letters", "body text words look like words"),
    "sim.render.WEAVE_MIN_AMPLITUDE": _render("1", "smooth papers get no weave pattern"),
    "sim.render.WEAVE_MIN_PERIOD_TX": _render("texels", "a pattern finer than two texels would alias"),
    "sim.render.WEAVE_SHADE_BGR": _render("BGR 0-255", "a visible but faint weave"),
    "sim.render.GLOSS_SLOPE": _render("1", "direction of the specular band"),
    "sim.render.GLOSS_OFFSET": _render("1", "position of the specular band"),
    "sim.render.GLOSS_WIDTH": _render("1", "width of the specular band"),
    "sim.render.GLOSS_SHADE_BGR": _render("BGR 0-255", "brightness of the specular band"),
    "sim.render.PAGE_NUMBER_BOTTOM_MM": _render("mm", "the page number stays on small pages"),
    "sim.render.TEXT_LINE_MM": _render("mm", "a book's line pitch"),
    "sim.render.TEXT_TOP_MM": _render("mm", "a clear band for the slip corner"),
    "sim.render.TEXT_RIGHT_MARGIN_MM": _render("mm", "a clear column for the page number"),
    "sim.render.TEXT_BOTTOM_MM": _render("mm", "a bottom margin"),
    "sim.render.TEXT_MIN_WIDTH_MM": _render("mm", "no text on tiny pages"),
    "sim.render.TEXT_LEFT_MM": _render("mm", "a left margin"),
    "sim.render.TEXT_WORDS": _render("words", "a line's words"),
    "sim.render.DISTRACTOR_SHARE": _render(
        "1", "printed numbers other than the page number, so that the page reader must find the right one"
    ),
    "sim.render.DISTRACTOR_END": _render("1", "years and counts in the body text"),
    "sim.render.FIGURE_END": _render("1", "figure numbers in the body text"),
    "sim.render.FIGURE_SUB_END": _render("1", "figure sub-numbers in the body text"),
    "sim.render.TEXT_FONT_SCALE": _render("1", "body text smaller than the page number"),
    "sim.render.DIGIT_FONT_PX": assume(
        "px",
        "taken as a Hershey simplex digit's height at font scale 1, so that the page number is PAGE_DIGIT_MM high",
        no_perturb=RENDER_ONLY,
        conflict="OpenCV's getTextSize gives 27 px for a digit at scale 1 and thickness 1 (the installed "
        "opencv-python), so the number is drawn about 1.2 x PAGE_DIGIT_MM high",
    ),
    "sim.render.DIGIT_STROKE_TX": _render("texels per texel/mm", "a page number's stroke, bold"),
    "sim.render.DIGIT_STROKE_MIN_TX": _render("texels", "a readable stroke at low resolution"),
    "sim.render.QR_SHARE": _render("1", "the QR symbol sits near the corner the hand grasps, not under it"),
    "sim.render.QR_MAX_X_MM": _render("mm", "on large layers the QR stays near the corner"),
    "sim.render.QR_MAX_Y_MM": _render("mm", "on large layers the QR stays near the corner"),
    "sim.render.QR_LARGE_LAYER_MM": _render("mm", "layers large enough for the larger QR modules"),
    "sim.render.QR_DARK": _render("grey 0-255", "a printed dark module"),
    "sim.render.QR_LIGHT": _render("grey 0-255", "a printed light module"),
    "sim.render.BACKGROUND_GRAIN": _render("grey levels", "the support plane is not perfectly uniform"),
    "sim.render.DEPTH_TILT_BIAS_SHARE": assume(
        "1",
        "a frame's depth error tilts across the image (multipath varies with the view angle); Intel's L515 "
        "specification gives no per-material figure",
        no_perturb=DEPTH_RENDER_ONLY,
    ),
    "sim.render.CURL_DRAW_DECAYS": assume(
        "decay lengths",
        "exp(-5) = 0.7 % of the corner's lift (0.01 mm of a 2 mm curl): beyond it the curl is far below the "
        "depth noise, so the drawing stops there",
        no_perturb=DEPTH_RENDER_ONLY,
    ),
    "sim.render.TEXTURE_CACHE": assume("textures", "textures kept rendered", no_perturb=SOFTWARE),
    "sim.render.PIXEL_CENTRE": sourced(
        "px",
        "derivation",
        "OpenCV's geometric transforms place pixel (i, j)'s centre at (i, j), so a texel's corner is half a "
        "texel off its centre",
        0.5,
    ),
    "sim.render.HELD_LIFT_BELOW_M": _render("m", "the held flap hangs below the fingertips"),
    "sim.render.HELD_SHADE": _render("1", "the held flap is in the hand's shadow"),
    "sim.render.FINGER_SPACING_M": assume(
        "m",
        "the two fingertips as drawn over the stack (the hand's CAD, Fig. S3D, gives no dimensions)",
        no_perturb="the drawn hand only (colour and rendered depth); the physics has its own geometry",
    ),
    "sim.render.FINGER_HALF_ALPHA_M": _render("m", "a drawn fingertip's half-length"),
    "sim.render.FINGER_HALF_BETA_M": _render("m", "a drawn fingertip's half-width"),
    "sim.render.FINGER_BGR": _render("BGR 0-255", "dark grey fingers"),
    "sim.render.SUBPIXEL_BITS": assume(
        "bits", "sub-pixel precision of the drawn polygons (OpenCV fillPoly's shift)", no_perturb=SOFTWARE
    ),
    "sim.render.SUBPIXEL_SCALE": sourced("1", "derivation", "2 ** SUBPIXEL_BITS", _subpixel_scale),
    "sim.render.BOX_END_MARGIN_PX": assume(
        "px", "a drawing box's exclusive end plus one pixel of margin", no_perturb=SOFTWARE
    ),
}

_OTHERS: dict[str, Spec] = {
    "sim.perception.PLAN_WINDOW_HALF_PX": assume(
        "px",
        "the ground-truth planner's 5 x 5 depth window (a median against depth noise)",
        no_perturb="the ground-truth planner of rendering trials only; the oracle's trials use the fast camera",
    ),
    "sim.identity.IDENTITY_CACHE_SIZE": assume("symbols", "QR symbols kept rendered", no_perturb=SOFTWARE),
    "sim.identity.QR_QUIET_ZONE_MODULES": sourced(
        "modules",
        "datasheet",
        "ISO/IEC 18004 (QR Code bar code symbology specification): a quiet zone 4 modules wide around the symbol",
        4,
    ),
    "tactile.sim.RAW_ZERO_LEVEL": assume(
        "grey 0-255", "the stand-in raw image's undeformed level, mid-range of uint8", no_perturb=SOFTWARE
    ),
    "ft.sim.STALE_AGE_FACTOR": assume(
        "1", "an injected stale fault is clearly stale (fault injection)", no_perturb=SOFTWARE
    ),
}

NAMED_ENTRIES: dict[str, Spec] = {**_PHYSICS, **_WORLD, **_STACKS, **_RENDER, **_OTHERS}
"""Entries of the constants named from the sim's formula literals, by ``<module without hardware.>.<NAME>``."""

__all__ = ["NAMED_ENTRIES"]
