"""A first surrogate of the cell: world state plus small pure physics functions that a later task can replace.

Learnability: the grasp outcome depends on hidden state (corner jitter, per-layer friction, the true top
surface under a noisy depth reading) that the depth crop, the tactile fields and the wrench reveal, so a
policy that reads its sensors can beat a blind one. Frames are those of hardware.arm.base; the sim's world
frame is attached to the support plane (tilt changes only the physics). Time is simulated: nothing sleeps
unless time_scale > 0.
"""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import dataclass

import cv2
import numpy as np
from pydantic import Field, field_validator

from hardware.arm.base import Pose
from hardware.camera.base import Intrinsics
from hardware.errors import SensorTimeout, StaleData
from hardware.scene import SceneInfo
from shared.config import StrictModel

FINGER_REACH_MM = 5.0
"""How far an inflated finger bends below its rest position; beyond the 3 mm standoff, so a slip touches."""
FINGER_WIDTH_MM = 8.0
"""A contact point further than this beyond the edge touches nothing."""
FINGER_GAP_M = 0.04
"""Distance from the index to the thumb fingertip along alpha."""
TACTILE_SPAN_MM = 20.0
"""Side of the square fingertip area the 25x25 field samples."""
LIFT_M = 0.02
"""Rise above the grasp height after which held layers count as lifted off the stack."""
SENSOR_TO_TIP_H = np.array([-0.02, 0.0, 0.12])
"""Index fingertip relative to the F/T sensor origin, in H (the sensor sits above, between the fingers)."""


@dataclass(frozen=True)
class Material:
    """Surrogate constants of one material; windows are half-widths, in mm after the slip."""

    thickness_mm: float
    finger_friction: float
    interlayer_friction: float
    stiffness_n_mm: float
    depth_noise_mm: float
    texture_amplitude: float
    texture_period_mm: float
    areal_density_g_m2: float
    slip_mm: float
    edge_opt_mm: float
    edge_window_mm: float
    press_opt_mm: float
    press_window_mm: float
    theta_opt_deg: float
    theta_gain: float
    adhesion_prob: float
    color_bgr: tuple[int, int, int]
    ink_bgr: tuple[int, int, int]


MATERIALS: dict[str, Material] = {
    # Smooth and stiff: slides far on slip, needs more press and a larger move; noisy depth (Table S3, S5).
    "printer_paper": Material(
        thickness_mm=0.08,
        finger_friction=0.35,
        interlayer_friction=0.25,
        stiffness_n_mm=0.9,
        depth_noise_mm=1.5,
        texture_amplitude=0.08,
        texture_period_mm=6.0,
        areal_density_g_m2=80.0,
        slip_mm=4.0,
        edge_opt_mm=9.0,
        edge_window_mm=3.5,
        press_opt_mm=4.0,
        press_window_mm=2.6,
        theta_opt_deg=3.0,
        theta_gain=0.3,
        adhesion_prob=0.02,
        color_bgr=(235, 240, 245),
        ink_bgr=(30, 30, 30),
    ),
    # Rough and soft: grips at once, small moves suffice; quieter depth.
    "winter_fabric": Material(
        thickness_mm=0.5,
        finger_friction=0.8,
        interlayer_friction=0.6,
        stiffness_n_mm=0.35,
        depth_noise_mm=0.6,
        texture_amplitude=0.5,
        texture_period_mm=2.5,
        areal_density_g_m2=300.0,
        slip_mm=1.5,
        edge_opt_mm=6.0,
        edge_window_mm=3.5,
        press_opt_mm=2.5,
        press_window_mm=2.8,
        theta_opt_deg=0.0,
        theta_gain=0.05,
        adhesion_prob=0.01,
        color_bgr=(90, 55, 40),
        ink_bgr=(220, 220, 220),
    ),
}


class SimConfig(StrictModel):
    """The simulated cell: stack, material, noise and fault injection."""

    seed: int = 0
    """Seed of every random stream of the world (layers, episodes, sensor noise, faults)."""
    material: str = "printer_paper"
    """Stack material, a key of hardware.sim.world.MATERIALS (printer_paper, winter_fabric)."""
    stack_layers: int = Field(default=50, ge=1)
    """Layers in the stack; the recycler restores all of them."""
    tilt_deg: float = Field(default=0.0, ge=0.0, le=60.0)
    """Workspace inclination; lowers interlayer friction so multi-layer grasps come easier."""
    corner_jitter_mm: float = Field(default=6.0, ge=0.0)
    """Std of the corner's offset from its nominal place, redrawn each time a layer goes and on reset."""
    corner_xy_m: tuple[float, float] = (0.08, 0.06)
    """Nominal world position of the stack's upper-right corner (+x, +y), metres."""
    stack_size_mm: tuple[float, float] = (210.0, 297.0)
    """Stack extent along world x and y, mm (A4)."""
    camera_height_m: float = 0.40
    """Height of the downward-looking camera above the plane origin."""
    camera_timeout_prob: float = Field(default=0.0, ge=0.0, le=1.0)
    """Probability that a capture raises SensorTimeout."""
    ft_nan_prob: float = Field(default=0.0, ge=0.0, le=1.0)
    """Probability that an F/T sample contains NaN (read raises InvalidReading)."""
    ft_stale_prob: float = Field(default=0.0, ge=0.0, le=1.0)
    """Probability that the F/T sample is old (read raises StaleData)."""
    tactile_stall_prob: float = Field(default=0.0, ge=0.0, le=1.0)
    """Probability that a tactile read finds the sensor stalled (raises StaleData)."""
    time_scale: float = Field(default=0.0, ge=0.0)
    """Real seconds slept per simulated second; 0 runs as fast as possible (tests, training), 1 for demos."""

    @field_validator("material")
    @classmethod
    def _known(cls, v: str) -> str:
        if v not in MATERIALS:
            raise ValueError(f"unknown material {v!r}; known: {', '.join(MATERIALS)}")
        return v


@dataclass(frozen=True)
class Layer:
    """One layer's own variation: no two layers are identical."""

    thickness_mm: float
    finger_friction: float
    interlayer_friction: float
    stuck: bool
    texture_phase: float
    texture_dir: float


# ---------------------------------------------------------------- pure physics


def sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-max(-60.0, min(60.0, x))))


def draw_layers(mat: Material, n: int, rng: np.random.Generator) -> list[Layer]:
    """Per-layer thickness and friction scatter, adhesion (stuck pages) and texture phase."""
    g = rng.standard_normal((n, 3)).clip(-2.5, 2.5)
    return [
        Layer(
            thickness_mm=mat.thickness_mm * (1.0 + 0.1 * g[i, 0]),
            finger_friction=mat.finger_friction * (1.0 + 0.12 * g[i, 1]),
            interlayer_friction=mat.interlayer_friction * (1.0 + 0.15 * g[i, 2]),
            stuck=bool(rng.random() < mat.adhesion_prob),
            texture_phase=float(rng.uniform(0.0, 2 * math.pi)),
            texture_dir=float(rng.uniform(0.0, math.pi)),
        )
        for i in range(n)
    ]


def edge_distance_mm(point_xy: np.ndarray, alpha_xy: np.ndarray, rect: tuple[float, ...]) -> float | None:
    """Signed distance along alpha from a point to where the ray leaves the rectangle (x0, y0, x1, y1).

    Positive: the point is on the layer and the edge lies ahead; negative: the point already overhangs it.
    None: the ray misses the rectangle or the rectangle lies ahead of the point (off the far side).
    """
    x0, y0, x1, y1 = rect
    t_lo, t_hi = -math.inf, math.inf
    for p, d, lo, hi in ((point_xy[0], alpha_xy[0], x0, x1), (point_xy[1], alpha_xy[1], y0, y1)):
        if abs(d) < 1e-12:
            if not lo <= p <= hi:
                return None
            continue
        ta, tb = (lo - p) / d, (hi - p) / d
        t_lo, t_hi = max(t_lo, min(ta, tb)), min(t_hi, max(ta, tb))
    if t_lo > t_hi or t_lo > 0.0:
        return None
    return float(t_hi * 1000.0)


def slip_offset_mm(mat: Material, layer: Layer) -> float:
    """How far the inflating index fingertip slides along alpha: further on smoother layers."""
    return mat.slip_mm * mat.finger_friction / layer.finger_friction


def theta_widen(mat: Material, theta_deg: float) -> float:
    """Tilting the hand near the material's best angle widens both windows (mostly for stiff paper)."""
    return 1.0 + mat.theta_gain * math.exp(-(((theta_deg - mat.theta_opt_deg) / 3.0) ** 2))


def edge_window_mm(mat: Material, theta_deg: float) -> tuple[float, float]:
    """Edge distances (after the slip) at which one layer buckles: further -> 0 layers, closer -> several."""
    w = mat.edge_window_mm * theta_widen(mat, theta_deg)
    return mat.edge_opt_mm - w, mat.edge_opt_mm + w


def press_window_mm(mat: Material, layer: Layer, tilt_deg: float, theta_deg: float) -> tuple[float, float]:
    """Press depths giving friction for one layer: lighter -> 0, harder drags the next layer along."""
    s = math.sin(math.radians(tilt_deg))
    opt = mat.press_opt_mm * (mat.finger_friction / layer.finger_friction) + 1.0 * s
    w = mat.press_window_mm * theta_widen(mat, theta_deg)
    hi_w = w * (mat.interlayer_friction / layer.interlayer_friction) * (1.0 - 0.4 * s)
    return opt - w, opt + hi_w


def grasp_outcome(
    edge_mm: float | None,
    press_mm: float,
    theta_deg: float,
    mat: Material,
    layer: Layer,
    tilt_deg: float,
    remaining: int,
    u: np.ndarray,
) -> int:
    """Layers held when both fingers close, from the contact geometry and three uniforms u in [0, 1)."""
    if remaining <= 0 or edge_mm is None or edge_mm < -FINGER_WIDTH_MM or press_mm <= 0.0:
        return 0
    soft = 0.3
    e_lo, e_hi = edge_window_mm(mat, theta_deg)
    p_lo, p_hi = press_window_mm(mat, layer, tilt_deg, theta_deg)
    p_zero = 1.0 - (1.0 - sigmoid((edge_mm - e_hi) / soft)) * (1.0 - sigmoid((p_lo - press_mm) / soft))
    if u[0] < p_zero:
        return 0
    p_multi = 1.0 - (1.0 - sigmoid((e_lo - edge_mm) / soft)) * (1.0 - sigmoid((press_mm - p_hi) / soft))
    if layer.stuck or u[1] < p_multi:
        return min(remaining, 2 + int(u[2] * 2))
    return 1


def tactile_field(
    contact_xy: np.ndarray,
    pose: Pose,
    rect: tuple[float, ...],
    press_mm: float,
    mat: Material,
    layer: Layer,
    noise: np.ndarray,
) -> np.ndarray:
    """Deformation field of a finger pressed press_mm onto the top layer; cells over no layer stay empty.

    Normal (gamma) load follows a contact patch modulated by the material's texture; alpha shear is the
    friction drag of the slip (magnitude ~ finger friction), beta shear the texture's sideways pull.
    """
    a = np.linspace(-TACTILE_SPAN_MM / 2, TACTILE_SPAN_MM / 2, 25)[:, None]
    b = np.linspace(-TACTILE_SPAN_MM / 2, TACTILE_SPAN_MM / 2, 25)[None, :]
    al, be = pose.alpha()[:2], pose.beta()[:2]
    wx = contact_xy[0] + (a * al[0] + b * be[0]) / 1000.0
    wy = contact_xy[1] + (a * al[1] + b * be[1]) / 1000.0
    x0, y0, x1, y1 = rect
    on = (wx >= x0) & (wx <= x1) & (wy >= y0) & (wy <= y1)
    field = noise.astype(np.float32, copy=True)
    if press_mm <= 0.0:
        return field
    phase = 2 * math.pi * (a * math.cos(layer.texture_dir) + b * math.sin(layer.texture_dir))
    phase = phase / mat.texture_period_mm + layer.texture_phase
    patch = np.exp(-(a**2 + b**2) / (2 * 5.0**2)) * on
    gamma = 0.2 * min(press_mm, 6.0) * patch * (1.0 + mat.texture_amplitude * np.sin(phase))
    field[..., 0] += -1.5 * layer.finger_friction * gamma
    field[..., 1] += 0.5 * mat.texture_amplitude * gamma * np.cos(phase)
    field[..., 2] += gamma
    return field


def contact_force_h(press_mm: float, on_frac: float, mat: Material, layer: Layer) -> np.ndarray:
    """Force the inflated index exerts on the layer, in H: pressing gives +f_gamma, the slip drag -f_alpha."""
    if press_mm <= 0.0:
        return np.zeros(3)
    fg = mat.stiffness_n_mm * press_mm * on_frac
    return np.array(
        [-layer.finger_friction * fg, 0.3 * mat.texture_amplitude * fg * math.sin(layer.texture_phase), fg]
    )


def wrench_from_force(force_h: np.ndarray) -> np.ndarray:
    """(f, m) at the sensor for a force acting at the index fingertip."""
    return np.concatenate([force_h, np.cross(SENSOR_TO_TIP_H, force_h)])


# ---------------------------------------------------------------- the world


class SimWorld:
    """State of one simulated cell, shared by all its sim devices."""

    def __init__(self, cfg: SimConfig, stack_id: str, intrinsics: Intrinsics, home: Pose) -> None:
        self.cfg = cfg
        self.mat = MATERIALS[cfg.material]
        self.stack_id = stack_id
        self.intrinsics = intrinsics
        ss = np.random.SeedSequence([cfg.seed, zlib.crc32(stack_id.encode())])
        r_layers, r_episode, r_noise, r_fault = (np.random.default_rng(s) for s in ss.spawn(4))
        self.rng_episode, self.rng_noise, self.rng_fault = r_episode, r_noise, r_fault
        self.layers = draw_layers(self.mat, cfg.stack_layers, r_layers)
        self._heights_mm = np.concatenate(
            [np.cumsum([x.thickness_mm for x in self.layers][::-1])[::-1], [0.0]]
        )
        self.layer_index = 0
        self.t = 0.0
        self.pose = home
        self.index_inflated = False
        self.thumb_inflated = False
        self.held = 0
        self.grasp_z = 0.0
        self.arm_stopped = False
        self.ft_bias = np.zeros(6)
        self.corner_xy = np.zeros(2)
        self._new_episode()
        self._bg_color, self._bg_depth = self._background()

    # -- bookkeeping
    def advance(self, dt: float) -> None:
        """Advance simulated time; sleep only when a demo asks for real time."""
        self.t += dt
        if self.cfg.time_scale > 0.0:
            time.sleep(dt * self.cfg.time_scale)

    def fault(self, prob: float) -> bool:
        return prob > 0.0 and bool(self.rng_fault.random() < prob)

    def _new_episode(self) -> None:
        """Redraw where the stack's corner lies, so that each trial differs."""
        jit = self.rng_episode.standard_normal(2) * self.cfg.corner_jitter_mm / 1000.0
        self.corner_xy = np.array(self.cfg.corner_xy_m) + jit

    @property
    def remaining(self) -> int:
        return self.cfg.stack_layers - self.layer_index

    @property
    def top_layer(self) -> Layer:
        return self.layers[min(self.layer_index, len(self.layers) - 1)]

    def top_mm(self) -> float:
        """Height of the top surface above the plane, mm."""
        return float(self._heights_mm[self.layer_index])

    def rect(self) -> tuple[float, float, float, float]:
        """Stack footprint (x0, y0, x1, y1), metres; the corner is (x1, y1)."""
        sx, sy = (s / 1000.0 for s in self.cfg.stack_size_mm)
        cx, cy = self.corner_xy
        return float(cx - sx), float(cy - sy), float(cx), float(cy)

    def hand_eye(self) -> np.ndarray:
        """Camera -> world transform of the downward camera: x_cam = +x_w, y_cam = -y_w, z_cam = -z_w."""
        t = np.eye(4)
        t[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
        t[:3, 3] = [0.0, 0.0, self.cfg.camera_height_m]
        return t

    def scene(self) -> SceneInfo:
        return SceneInfo(
            self.stack_id, self.cfg.material, self.cfg.tilt_deg, self.layer_index, self.cfg.stack_layers
        )

    def reported_layers(self) -> int | None:
        return self.held

    def reset_stack(self) -> None:
        """Recycler: all layers back, hand empty."""
        self.layer_index = 0
        self.held = 0
        self._new_episode()
        self.advance(5.0)

    # -- contact geometry
    def press_mm(self, pose: Pose, inflated: bool) -> float:
        """How far the index (bent by its reach when inflated) pushes below the top surface, mm."""
        return self.top_mm() - pose.z * 1000.0 + (FINGER_REACH_MM if inflated else 0.0)

    def index_contact_xy(self, pose: Pose) -> np.ndarray:
        """Where the inflated index fingertip ends up after slipping along alpha."""
        return pose.xyz[:2] + pose.alpha()[:2] * slip_offset_mm(self.mat, self.top_layer) / 1000.0

    def _contact_edge_mm(self, pose: Pose) -> float | None:
        return edge_distance_mm(self.index_contact_xy(pose), pose.alpha()[:2], self.rect())

    # -- actuation
    def set_pose(self, pose: Pose) -> None:
        d = float(np.linalg.norm(pose.xyz - self.pose.xyz))
        self.pose = pose
        self.arm_stopped = False
        self.advance(0.2 + d / 0.1)

    def set_fingers(self, index: bool, thumb: bool, settle_s: float = 1.0) -> None:
        """Valve change; closing both fingers grasps, opening one afterwards releases what is held.

        Lifted layers are put aside (the page is turned); unlifted ones fall back onto the stack.
        """
        was_both = self.index_inflated and self.thumb_inflated
        if was_both and not (index and thumb):
            if self.lifted():
                self.layer_index = min(self.cfg.stack_layers, self.layer_index + self.held)
            self.held = 0
            self._new_episode()  # a grasp attempt always nudges the stack, so every trial differs
        self.index_inflated, self.thumb_inflated = index, thumb
        if index and thumb and not was_both:
            self.held = grasp_outcome(
                self._contact_edge_mm(self.pose),
                self.press_mm(self.pose, True),
                self.pose.theta_deg,
                self.mat,
                self.top_layer,
                self.cfg.tilt_deg,
                self.remaining,
                self.rng_episode.random(3),
            )
            self.grasp_z = self.pose.z
        self.advance(settle_s)

    def lifted(self) -> bool:
        return self.held > 0 and self.pose.z > self.grasp_z + LIFT_M

    # -- sensing
    def tactile(self, finger: str) -> np.ndarray:
        noise = self.rng_noise.standard_normal((25, 25, 3)).astype(np.float32) * 0.005
        if self.held and self.index_inflated and self.thumb_inflated:
            noise[..., 2] += 0.3  # a pinched layer loads the whole pad
            return noise
        if finger != "index" or not self.index_inflated or self.remaining <= 0:
            return noise
        return tactile_field(
            self.index_contact_xy(self.pose),
            self.pose,
            self.rect(),
            self.press_mm(self.pose, True),
            self.mat,
            self.top_layer,
            noise,
        )

    def _wrench_clean(self) -> np.ndarray:
        f = np.zeros(3)
        if self.remaining > 0 and not self.lifted():
            if self.index_inflated:
                edge = self._contact_edge_mm(self.pose)
                on = 0.0 if edge is None else float(np.clip(0.5 + edge / FINGER_WIDTH_MM, 0.0, 1.0))
                f += contact_force_h(self.press_mm(self.pose, True), on, self.mat, self.top_layer)
            rigid = self.press_mm(self.pose, False)
            if rigid > 0.0 and self._contact_edge_mm(self.pose) is not None:
                f[2] += 5.0 * rigid
        if self.lifted():
            area = self.cfg.stack_size_mm[0] * self.cfg.stack_size_mm[1] / 1e6
            f[2] -= self.held * area * self.mat.areal_density_g_m2 / 1000.0 * 9.81
        return wrench_from_force(f)

    def wrench(self) -> np.ndarray:
        noise = self.rng_noise.standard_normal(6) * np.array([0.02, 0.02, 0.02, 0.001, 0.001, 0.001])
        return self._wrench_clean() + noise - self.ft_bias

    def zero_ft(self) -> None:
        self.ft_bias = self._wrench_clean()

    def _background(self) -> tuple[np.ndarray, np.ndarray]:
        intr = self.intrinsics
        rng = np.random.default_rng(self.cfg.seed)
        tex = rng.integers(-8, 9, size=(intr.height, intr.width, 1))
        color = np.clip(np.array([70, 75, 80]) + tex, 0, 255).astype(np.uint8)
        depth = np.full((intr.height, intr.width), self.cfg.camera_height_m, dtype=np.float32)
        return color, depth

    def project_world(self, p_w: np.ndarray) -> tuple[float, float]:
        he = self.hand_eye()
        p_c = he[:3, :3].T @ (np.asarray(p_w, dtype=np.float64) - he[:3, 3])
        return self.intrinsics.project(p_c)

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Colour and depth from the downward camera: stack polygon, page number, material depth noise."""
        intr = self.intrinsics
        color = self._bg_color.copy()
        mask = np.zeros((intr.height, intr.width), dtype=np.uint8)
        shown = self.layer_index + (self.held if self.lifted() else 0)
        top_m = float(self._heights_mm[min(shown, self.cfg.stack_layers)]) / 1000.0
        if shown < self.cfg.stack_layers:
            x0, y0, x1, y1 = self.rect()
            pts = [
                self.project_world(np.array([x, y, top_m]))
                for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
            ]
            poly = [np.round(np.array(pts) * 16).astype(np.int32).reshape(-1, 2)]
            cv2.fillPoly(mask, poly, 1, lineType=cv2.LINE_8, shift=4)
            cv2.fillPoly(color, poly, self.mat.color_bgr, lineType=cv2.LINE_8, shift=4)
            uc, vc = pts[2]
            org = (int(uc) - 80, int(vc) + 40)
            cv2.putText(color, str(shown + 1), org, cv2.FONT_HERSHEY_SIMPLEX, 0.9, self.mat.ink_bgr, 2)
        std = np.where(mask > 0, np.float32(self.mat.depth_noise_mm / 1000.0), np.float32(0.001))
        noise = self.rng_noise.standard_normal((intr.height, intr.width), dtype=np.float32)
        depth = self._bg_depth - mask.astype(np.float32) * np.float32(top_m) + noise * std
        return color, depth.astype(np.float32)

    # -- oracle
    def oracle_action(self, slip_pose: Pose | None = None) -> tuple[float, float, float]:
        """Best (dx_mm, dz_mm, dtheta_deg) from hidden state, relative to a hand at slip_pose (default: now).

        It centres the index contact in the edge window and the press in the press window for the current
        top layer and corner; a benchmark's upper bound, never available to a policy.
        """
        pose = self.pose if slip_pose is None else slip_pose
        theta = self.mat.theta_opt_deg
        e_lo, e_hi = edge_window_mm(self.mat, theta)
        p_lo, p_hi = press_window_mm(self.mat, self.top_layer, self.cfg.tilt_deg, theta)
        edge = self._contact_edge_mm(pose)
        if edge is None:  # contact off the stack: aim from the fingertip itself
            edge = edge_distance_mm(pose.xyz[:2], pose.alpha()[:2], self.rect()) or 0.0
        dx = edge - 0.5 * (e_lo + e_hi)
        dz = 0.5 * (p_lo + p_hi) - self.press_mm(pose, True)
        return float(dx), float(dz), float(theta - pose.theta_deg)

    # -- faults
    def check_camera(self) -> None:
        if self.fault(self.cfg.camera_timeout_prob):
            raise SensorTimeout("sim camera: no frame within the timeout (injected)")

    def check_tactile(self) -> None:
        if self.fault(self.cfg.tactile_stall_prob):
            raise StaleData("sim tactile: sensor stalled (injected)")

    def ft_fault(self) -> str | None:
        if self.fault(self.cfg.ft_nan_prob):
            return "nan"
        if self.fault(self.cfg.ft_stale_prob):
            return "stale"
        return None


__all__ = [
    "MATERIALS",
    "Layer",
    "Material",
    "SimConfig",
    "SimWorld",
    "edge_distance_mm",
    "grasp_outcome",
]
