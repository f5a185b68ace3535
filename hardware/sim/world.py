"""The simulated cell's world: one stack on a support plane, the hand's pose and valves, and the hidden state.

Every sim device of a cell reads and writes one SimWorld. Frames are those of hardware.arm.base; the world
frame is attached to the support plane, so tilt changes only the physics (hardware.sim.physics), never the
camera's view. The stack has its own frame: origin at the top layer's upper-right corner, x towards the
right edge, y towards the top edge, rotated by the stack's in-plane orientation (yaw). Time is simulated:
nothing sleeps unless time_scale > 0 (``--realtime``: about 16 s per trial, like the paper's robot).
"""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from hardware.arm.base import Pose
from hardware.camera.base import Intrinsics
from hardware.errors import SensorTimeout, StaleData
from hardware.scene import SceneInfo
from hardware.sim import physics as ph
from hardware.sim.identity import layer_identity
from hardware.sim.materials import MATERIALS, IdentityKind, Material
from hardware.sim.plant import Plant, PlantState
from hardware.sim.render import LayerLook, Renderer, View
from hardware.sim.stacks import STACKS, Layers, StackSpec, draw_layers
from shared.config import StrictModel
from shared.spaces import COARSE, FINE

LIFT_M = 0.02
"""Rise above the grasp height after which held layers count as lifted off the stack."""
GRASP_CLOSE_S = 1.5
"""Simulated time for both fingers to close on the layer."""
TURN_S = 4.0
"""Simulated time to put a lifted layer aside (turn the page) when the fingers open."""
RECYCLE_S = 20.0
"""Simulated time of the recycling mechanism."""
SLIP_DIRECTION_TOL_DEG = 1e-9
LOOSENING_START = 0.5
"""The layers' fluffing before the first episode draws its own (every episode redraws it, 0..1)."""
COMPRESSED_COMPLIANCE_LOSS = 0.6
"""Share of a layer's compliance lost once it is compressed to its maximum (flattened fabric is stiffer)."""
TOP_FLOOR_SHARE = 0.5
"""The top never reads lower than this share of the bottom layer's fresh thickness (fluff cannot sink it)."""
RESET_COMPRESSION_KEEP = 0.9
"""Share of its compression a layer keeps through the recycler's reset (compressed fabric recovers a little)."""
LAST_LAYER_NEXT_FRICTION = 10.0
"""Friction under the second layer when the top layer is the last one: there is no second layer (a stack of
one cannot give a multi-layer grasp), so a value no press can overcome."""
ARM_SETTLE_S = 0.3
"""Simulated time of every arm move besides its travel."""
ARM_SPEED_M_S = 0.1
"""Simulated speed of the arm's travel."""
COMPRESS_NEXT_SHARE = 0.5
"""Share of a grasp's compression the second layer takes (the top one takes it all)."""
ORACLE_COARSE_MARGIN = 0.01
"""Success probability by which the coarse grid's best action must beat the fine grid's for the oracle to
take it (it prefers the fine space)."""


@dataclass(frozen=True)
class SlipContact:
    """The inflated index resting on the top layer: what its touch and force readings follow."""

    state: ph.TopState
    force_n: float
    deflection_mm: float
    mu: float
    """Friction the drag settled at (finger-layer when the tip slid, the interface's when the layer moved)."""
    slid: bool
    slide_mm: float
    """How far the pad slid along alpha while the finger inflated (where it rests: the F/T's moments)."""
    edge_mm: float
    phase: float
    direction: float


class SimConfig(StrictModel):
    """The simulated cell: object, size, tilt, wear, noise and fault injection."""

    seed: int = 0
    """Seed of every random stream of the world (layers, episodes, sensor noise, faults)."""
    material: str = "printer_paper"
    """Object in the cell, a key of hardware.sim.stacks.STACKS (book, printer_paper, winter_fabric, towel, ...)."""
    size: Literal["small", "medium", "large"] = "medium"
    """Object size of the size table: A6/A4/A2 paper, 15/30/45 cm towels, XXS/S/L T-shirts."""
    stack_layers: int | None = Field(default=None, ge=1, le=2000)
    """Layers in the stack (None: the object's usual count); the recycler restores all of them."""
    tilt_deg: float = Field(default=0.0, ge=0.0, le=60.0)
    """Workspace inclination (0, 30, 60 or anything between): loosens the layers."""
    wear: float = Field(default=0.6, ge=0.0, le=1.0)
    """How worn the stack starts: fraction of each fabric layer's maximal compression already reached."""
    corner_jitter_mm: float = Field(default=3.0, ge=0.0, le=20.0)
    """Std of the stack's displacement from its nominal place after every grasp and reset."""
    yaw_jitter_deg: float = Field(default=1.0, ge=0.0, le=10.0)
    """Std of the stack's in-plane rotation after every grasp and reset."""
    stack_yaw_deg: float = Field(default=0.0, ge=-30.0, le=30.0)
    """Nominal in-plane orientation of the stack, degrees counter-clockwise."""
    corner_xy_m: tuple[float, float] = (0.10, 0.14)
    """Nominal world position of the stack's upper-right corner, metres (in view of the camera)."""
    stack_size_mm: tuple[float, float] | None = None
    """Override the object's size (width, height), mm."""
    camera_height_m: float = Field(default=0.40, gt=0.1, le=2.0)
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
    """Real seconds slept per simulated second; 0 runs as fast as possible (tests, training), 1 is real time."""
    plant_file: Path | None = None
    """Keep the valves' and arm's state in this file, so it outlives the process as real hardware does."""

    @field_validator("material")
    @classmethod
    def _known(cls, v: str) -> str:
        if v not in STACKS:
            raise ValueError(f"unknown object {v!r}; known: {', '.join(STACKS)}")
        return v


class SimWorld:
    """State of one simulated cell, shared by all its sim devices."""

    def __init__(self, cfg: SimConfig, stack_id: str, intrinsics: Intrinsics, home: Pose) -> None:
        self.cfg = cfg
        self.spec: StackSpec = STACKS[cfg.material]
        self.size_mm: tuple[float, float] = cfg.stack_size_mm or self.spec.sizes_mm[cfg.size]
        self.stack_id = stack_id
        self.intrinsics = intrinsics
        ss = np.random.SeedSequence([cfg.seed, zlib.crc32(stack_id.encode())])
        r_layers, r_episode, r_noise, r_fault, r_render = (np.random.default_rng(s) for s in ss.spawn(5))
        self.rng_episode, self.rng_noise, self.rng_fault = r_episode, r_noise, r_fault
        self.n_layers = cfg.stack_layers or self.spec.layers
        self.layers: Layers = draw_layers(self.spec, self.n_layers, r_layers, cfg.wear)
        self._texture_seed = int(r_layers.integers(0, 2**31))
        self._recompute_heights()
        self.renderer = Renderer(intrinsics, cfg.camera_height_m, r_render)
        self.layer_index = 0
        self.t = 0.0
        self.pose = home
        self.index_inflated = False
        self.thumb_inflated = False
        self.held = 0
        self.grasp_z = 0.0
        self.grasp_force_n = 0.0
        self.arm_stopped = False
        self.plant: Plant | None = None
        if cfg.plant_file is not None:
            self.plant = Plant(cfg.plant_file)
            st = self.plant.state
            self.index_inflated, self.thumb_inflated, self.arm_stopped = st.index, st.thumb, st.arm_stopped
        self.ft_bias = np.zeros(6)
        self.corner_xy = np.array(cfg.corner_xy_m, dtype=np.float64)
        self.yaw_deg = cfg.stack_yaw_deg
        self.loosening = LOOSENING_START
        self.stuck = False
        self.fluff_mm = 0.0
        self.layer_index = 0
        self.grasps = 0
        self._contact_key: tuple[object, ...] | None = None
        self._contact: SlipContact | None = None
        self._new_episode()

    # ------------------------------------------------------------ bookkeeping
    def advance(self, dt: float) -> None:
        """Advance simulated time; sleep only when real time is asked for."""
        self.t += dt
        if self.cfg.time_scale > 0.0:
            time.sleep(dt * self.cfg.time_scale)

    def fault(self, prob: float) -> bool:
        return prob > 0.0 and bool(self.rng_fault.random() < prob)

    def _new_episode(self) -> None:
        """The stack is nudged by every grasp and reset, and gravity fluffs its layers anew."""
        r = self.rng_episode
        jit = r.standard_normal(2) * self.cfg.corner_jitter_mm / 1000.0
        self.corner_xy = np.array(self.cfg.corner_xy_m) + jit
        self.yaw_deg = self.cfg.stack_yaw_deg + float(r.standard_normal()) * self.cfg.yaw_jitter_deg
        self.loosening = float(r.random())
        k = min(self.layer_index, self.n_layers - 1)
        self.stuck = bool(r.random() < self.layers.adhesion_prob[k])
        self.fluff_mm = float(r.standard_normal()) * self.layers.material[k].fluff_mm
        self._contact_key = None

    def _recompute_heights(self) -> None:
        t = self.layers.thickness_mm()
        self._heights_mm = np.concatenate([np.cumsum(t[::-1])[::-1], [0.0]])
        t0 = self.layers.thickness0_mm
        self._pre_mm = np.concatenate([np.cumsum(t0[::-1])[::-1], [0.0]])
        comp = np.array([m.compressibility for m in self.layers.material])
        cmax = np.array([max(m.compress_max, 1e-9) for m in self.layers.material])
        per = t * comp * (1.0 - COMPRESSED_COMPLIANCE_LOSS * self.layers.compression / cmax)
        self._compliance = np.concatenate([np.cumsum(per[::-1])[::-1], [0.0]]) + ph.SUPPORT_COMPLIANCE_MM_N

    @property
    def stack_layers(self) -> int:
        return self.n_layers

    @property
    def remaining(self) -> int:
        return self.n_layers - self.layer_index

    @property
    def mat(self) -> Material:
        """Material of the current top layer."""
        return self.layers.material[min(self.layer_index, self.n_layers - 1)]

    def top_mm(self) -> float:
        """Height of the top surface above the plane (away from the curled corner), mm."""
        if self.layer_index >= self.n_layers:
            return 0.0
        return max(
            float(self._heights_mm[self.layer_index]) + self.fluff_mm,
            TOP_FLOOR_SHARE * self.layers.thickness0_mm[-1],
        )

    def pre_measured_mm(self) -> float:
        """The top's height as a profile measured on the fresh stack predicts it (blind to compression)."""
        return float(self._pre_mm[self.layer_index])

    def compliance_mm_n(self) -> float:
        return float(self._compliance[self.layer_index])

    # ------------------------------------------------------------ geometry
    def _rot(self) -> tuple[float, float]:
        a = math.radians(self.yaw_deg)
        return math.cos(a), math.sin(a)

    def top_corner_xy(self, index: int | None = None) -> np.ndarray:
        """World position (m) of the upper-right corner of layer ``index`` (default: the top layer)."""
        k = self.layer_index if index is None else index
        k = min(k, self.n_layers - 1)
        c, s = self._rot()
        ox, oy = self.layers.offset_mm[k] / 1000.0
        return self.corner_xy + np.array([c * ox - s * oy, s * ox + c * oy])

    def to_stack_mm(self, xy_w: np.ndarray) -> np.ndarray:
        """World xy (m, shape (..., 2)) -> the top layer's frame, mm."""
        c, s = self._rot()
        d = (np.asarray(xy_w, dtype=np.float64) - self.top_corner_xy()) * 1000.0
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)

    def stack_to_world(self, xs_mm: float, ys_mm: float) -> np.ndarray:
        c, s = self._rot()
        return self.top_corner_xy() + np.array([c * xs_mm - s * ys_mm, s * xs_mm + c * ys_mm]) / 1000.0

    def rect(self) -> tuple[float, float, float, float]:
        """Axis-aligned world bounding box (x0, y0, x1, y1) of the top layer, metres; its corner is near (x1, y1)."""
        w, h = self.size_mm
        pts = np.array([self.stack_to_world(x, y) for x, y in ((0, 0), (-w, 0), (-w, -h), (0, -h))])
        return float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()), float(pts[:, 1].max())

    def hand_eye(self) -> np.ndarray:
        """Camera -> world transform of the downward camera: x_cam = +x_w, y_cam = -y_w, z_cam = -z_w."""
        t = np.eye(4)
        t[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
        t[:3, 3] = [0.0, 0.0, self.cfg.camera_height_m]
        return t

    def project_world(self, p_w: np.ndarray) -> tuple[float, float]:
        he = self.hand_eye()
        p_c = he[:3, :3].T @ (np.asarray(p_w, dtype=np.float64) - he[:3, 3])
        return self.intrinsics.project(p_c)

    def edge_distances_mm(
        self, xy_w: np.ndarray, yaw_deg: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For contact points (world m, (..., 2)): distance along alpha to the edge ahead, to the side edge, on-stack."""
        p = self.to_stack_mm(xy_w)
        w, h = self.size_mm
        rel = math.radians(yaw_deg - self.yaw_deg)
        da = np.array([math.cos(rel), math.sin(rel)])
        db = np.array([math.sin(rel), -math.cos(rel)])
        ahead, hit = _ray_exit(p, da, w, h)
        s1, h1 = _ray_exit(p, db, w, h)
        s2, h2 = _ray_exit(p, -db, w, h)
        side = np.minimum(np.where(h1, s1, -np.inf), np.where(h2, s2, -np.inf))
        return ahead, side, hit & np.isfinite(side)

    def surface_mm_at(self, xy_w: np.ndarray) -> np.ndarray:
        """Height of the top surface at world points, including the curl of the top layer's corner."""
        p = self.to_stack_mm(xy_w)
        r = np.hypot(p[..., 0], p[..., 1])
        curl = self.layers.curl_mm[min(self.layer_index, self.n_layers - 1)]
        return self.top_mm() + curl * np.exp(-r / ph.CURL_DECAY_MM)

    # ------------------------------------------------------------ scene source
    def layer_kind(self, index: int) -> IdentityKind:
        return self.layers.material[min(index, self.n_layers - 1)].identity

    def layer_sequence(self) -> list[str]:
        """The identities of the stack's layers from the top of the full stack: what a lab registers."""
        return [layer_identity(self.stack_id, self.layer_kind(i), i) for i in range(self.n_layers)]

    def scene(self) -> SceneInfo:
        return SceneInfo(
            self.stack_id,
            self.cfg.material,
            self.cfg.tilt_deg,
            self.layer_index,
            self.n_layers,
            identity_kind=self.layer_kind(self.layer_index),
        )

    def reported_layers(self) -> int | None:
        return self.held

    def reset_stack(self) -> None:
        """Recycler: all layers back, hand empty; compressed fabric recovers a little."""
        self.layer_index = 0
        self.held = 0
        self.layers.compression *= RESET_COMPRESSION_KEEP
        self._recompute_heights()
        self._new_episode()
        self.advance(RECYCLE_S)

    # ------------------------------------------------------------ hidden state
    def top_state(self) -> ph.TopState:
        k = min(self.layer_index, self.n_layers - 1)
        L = self.layers
        j = min(k + 1, self.n_layers - 1)
        nxt = float(L.under_friction[j]) if k + 1 < self.n_layers else LAST_LAYER_NEXT_FRICTION
        return ph.TopState(
            mat=L.material[k],
            finger_friction=float(L.finger_friction[k]),
            under_friction=float(L.under_friction[k]),
            next_friction=nxt,
            stuck=self.stuck,
            bending_n_mm=self.layer_bending_n_mm(k),
            next_bending_n_mm=self.layer_bending_n_mm(j),
            next_weight_n_m2=self.layer_weight_n(j) / (self.size_mm[0] * self.size_mm[1] / 1e6),
            compliance_mm_n=self.compliance_mm_n(),
            tilt_deg=self.cfg.tilt_deg,
            loosening=self.loosening,
            remaining=self.remaining,
        )

    def layer_bending_n_mm(self, index: int) -> float:
        """Bending rigidity of one layer: its material's, per-layer variation, times its plies (unbonded plies
        bend independently, so their rigidities add: a folded T-shirt or a flat bag is stiffer than its cloth)."""
        return (
            self.layers.material[index].bending_n_mm * float(self.layers.bend_mult[index]) * self.spec.plies
        )

    def layer_weight_n(self, index: int) -> float:
        """Weight of one layer (N): density x uncompressed thickness x area x g (plies included)."""
        area_m2 = self.size_mm[0] * self.size_mm[1] / 1e6
        mass_kg = (
            self.layers.material[index].density_g_cm3 * float(self.layers.thickness0_mm[index]) * area_m2
        )
        return mass_kg * ph.GRAVITY_M_S2

    def held_weight_n(self) -> float:
        """Weight of the layers the hand holds (N)."""
        top = self.layer_index
        return sum(self.layer_weight_n(i) for i in range(top, min(top + self.held, self.n_layers)))

    def grasp_geometry(
        self,
        pose: Pose,
        dx_mm: np.ndarray | float = 0.0,
        dz_mm: np.ndarray | float = 0.0,
        dtheta_deg: np.ndarray | float = 0.0,
        slide_extra_mm: float = 0.0,
    ) -> ph.GraspGeometry:
        """Where the index would land if the hand at ``pose`` moved by (dx, dz, dtheta) in H and closed."""
        st = self.top_state()
        dx = np.asarray(dx_mm, dtype=np.float64)
        dz = np.asarray(dz_mm, dtype=np.float64)
        theta = pose.theta_deg + np.asarray(dtheta_deg, dtype=np.float64)
        dx, dz, theta = np.broadcast_arrays(dx, dz, theta)
        al = pose.alpha()[:2]
        hand_xy = pose.xyz[:2] + al * dx[..., None] / 1000.0
        tip_z_mm = pose.z * 1000.0 - dz
        gap0 = tip_z_mm - self.surface_mm_at(hand_xy)
        pen0 = ph.REACH_MM + ph.THETA_LEVER_MM * np.sin(np.radians(theta)) - gap0
        _, defl = ph.contact_force(pen0, st.compliance_mm_n)
        slide = ph.slide_mm(st.mat, st.finger_friction, defl, st.tilt_deg) + slide_extra_mm
        contact = hand_xy + al * slide[..., None] / 1000.0
        edge, side, on = self.edge_distances_mm(contact, pose.yaw_deg)
        gap = tip_z_mm - self.surface_mm_at(contact)
        return ph.GraspGeometry(edge, side, gap, theta, on & (self.remaining > 0))

    # ------------------------------------------------------------ actuation
    def set_pose(self, pose: Pose) -> None:
        d = float(np.linalg.norm(pose.xyz - self.pose.xyz))
        self.pose = pose
        self.arm_stopped = False
        self._contact_key = None
        self._to_plant("move")
        self.advance(ARM_SETTLE_S + d / ARM_SPEED_M_S)

    def place(self, pose: Pose) -> None:
        """Where the arm is when its driver starts: no motion, nothing commanded."""
        self.pose = pose
        self._contact_key = None

    def stop_arm(self) -> None:
        self.arm_stopped = True
        self._to_plant("stop")

    def _to_plant(self, event: str) -> None:
        if self.plant is not None:
            self.plant.set(event, PlantState(self.index_inflated, self.thumb_inflated, self.arm_stopped))

    def set_fingers(self, index: bool, thumb: bool, settle_s: float = 1.0) -> None:
        """Valve change; closing both fingers grasps, opening one afterwards releases what is held.

        Lifted layers are put aside (the page is turned); unlifted ones fall back onto the stack.
        """
        was_both = self.index_inflated and self.thumb_inflated
        if was_both and not (index and thumb):
            if self.lifted():
                self.layer_index = min(self.n_layers, self.layer_index + self.held)
                self.advance(TURN_S)
            self.held = 0
            self.grasp_force_n = 0.0
            self._new_episode()  # a grasp attempt always nudges the stack, so every trial differs
        self.index_inflated, self.thumb_inflated = index, thumb
        self._contact_key = None
        self._to_plant("valves")
        if index and thumb and not was_both:
            self._grasp()
            self.advance(GRASP_CLOSE_S - settle_s)
        self.advance(settle_s)

    def _grasp(self) -> None:
        self.grasps += 1
        if self.remaining <= 0:
            self.held = 0
            return
        st = self.top_state()
        jitter = float(self.rng_episode.standard_normal()) * ph.SLIDE_JITTER_MM
        geo = self.grasp_geometry(self.pose, slide_extra_mm=jitter)
        odds = ph.grasp_odds(st, geo)
        self.held = ph.sample_outcome(odds, self.remaining, self.rng_episode.random(3))
        self.grasp_force_n = float(odds.force_n)
        self.grasp_z = self.pose.z
        self._compress(self.grasp_force_n)

    def _compress(self, force_n: float) -> None:
        """Repeated grasps flatten fabric: the top layer most, the one below half as much."""
        L = self.layers
        for k, share in ((self.layer_index, 1.0), (self.layer_index + 1, COMPRESS_NEXT_SHARE)):
            if k < self.n_layers:
                m = L.material[k]
                gain = min(1.0, m.compress_rate * force_n * share)
                L.compression[k] += gain * (m.compress_max - L.compression[k])
        self._recompute_heights()

    def lifted(self) -> bool:
        return self.held > 0 and self.pose.z > self.grasp_z + LIFT_M

    # ------------------------------------------------------------ the slip contact
    def index_contact(self) -> SlipContact:
        """The inflated index on the top layer at the current pose (memoised until pose or valves change)."""
        key = (self.pose, self.index_inflated, self.thumb_inflated, self.layer_index)
        if key == self._contact_key and self._contact is not None:
            return self._contact
        st = self.top_state()
        pose = self.pose
        geo = self.grasp_geometry(pose)
        pen = ph.REACH_MM + ph.THETA_LEVER_MM * math.sin(math.radians(pose.theta_deg)) - float(geo.gap_mm)
        touching = bool(geo.on_stack) and pen > 0.0 and float(geo.edge_mm) > -ph.PAD_ALPHA_MM / 2
        force, defl = ph.contact_force(pen, st.compliance_mm_n) if touching else (np.zeros(()), np.zeros(()))
        r_lift = float(ph.lift_resistance(st, geo.edge_mm, geo.side_mm, geo.theta_deg))
        r2 = float(ph.second_layer_resistance(st, geo.edge_mm, geo.side_mm, geo.theta_deg))
        mu, slid = ph.drag_friction(st, float(force), r_lift, r2)
        k = min(self.layer_index, self.n_layers - 1)
        self._contact = SlipContact(
            state=st,
            force_n=float(force),
            deflection_mm=float(defl),
            mu=mu,
            slid=slid,
            slide_mm=float(ph.slide_mm(st.mat, st.finger_friction, defl, st.tilt_deg)),
            edge_mm=float(geo.edge_mm),
            phase=float(self.layers.texture_phase[k]),
            direction=float(self.layers.texture_dir[k]) - math.radians(pose.yaw_deg - self.yaw_deg),
        )
        self._contact_key = key
        return self._contact

    def _on_layer_mask(self, pose: Pose, edge_mm: float) -> np.ndarray:
        """Tactile cells that lie over the top layer (cells past the edge ahead see nothing)."""
        return (ph.GRID_A <= edge_mm).astype(np.float64)

    # ------------------------------------------------------------ sensing
    def tactile(self, finger: str) -> np.ndarray:
        noise = self.rng_noise.standard_normal((25, 25, 3)).astype(np.float32) * np.float32(0.005)
        if self.held and self.index_inflated and self.thumb_inflated:  # both pads pinch the held layer
            return ph.pinch_field(self.grasp_force_n, self.held_weight_n() if self.lifted() else 0.0, noise)
        if finger != "index" or not self.index_inflated or self.thumb_inflated or self.remaining <= 0:
            return noise
        c = self.index_contact()
        if c.force_n == 0.0:
            return noise
        on = self._on_layer_mask(self.pose, c.edge_mm)
        return ph.tactile_field(
            c.state, c.force_n, c.deflection_mm, on, c.phase, c.direction, c.slid, c.mu, noise
        )

    def _wrench_clean(self) -> np.ndarray:
        fingers = int(self.index_inflated) + int(self.thumb_inflated)
        if self.index_inflated and not self.thumb_inflated and self.remaining > 0:
            c = self.index_contact()
            w = ph.slip_wrench(c.state, c.force_n, c.deflection_mm, c.slide_mm, c.mu, c.phase)
            return w + ph.inflation_torque(self.cfg.tilt_deg, fingers)
        f = np.zeros(3)
        if self.lifted():
            f[2] -= self.held_weight_n()
        elif self.index_inflated and self.thumb_inflated:
            f[2] += self.grasp_force_n
        elif self.remaining > 0:  # a deflated finger pushed into the stack is soft too
            gap = self.pose.z * 1000.0 - float(self.surface_mm_at(self.pose.xyz[:2]))
            _, _, on = self.edge_distances_mm(self.pose.xyz[:2], self.pose.yaw_deg)
            if gap < 0.0 and bool(on):
                force, _ = ph.contact_force(-gap, self.compliance_mm_n())
                f[2] += float(force)
        w = ph.wrench_from_force(f)
        return w + ph.inflation_torque(self.cfg.tilt_deg, fingers)

    def wrench(self) -> np.ndarray:
        noise = self.rng_noise.standard_normal(6) * np.array([0.02, 0.02, 0.02, 0.001, 0.001, 0.001])
        return self._wrench_clean() + noise - self.ft_bias

    def zero_ft(self) -> None:
        self.ft_bias = self._wrench_clean()

    # ------------------------------------------------------------ camera
    def _look(self, index: int) -> LayerLook:
        L = self.layers
        return LayerLook(
            index=index,
            material=L.material[index],
            color_bgr=tuple(int(c) for c in L.color_bgr[index]),  # type: ignore[arg-type]
            identity=layer_identity(self.stack_id, L.material[index].identity, index),
            kind=L.material[index].identity,
            size_mm=self.size_mm,
            texture_seed=self._texture_seed + index,
        )

    def view(self) -> View:
        """What the camera sees now: the visible top layer, and a held layer and the hand after a grasp."""
        lifted = self.lifted()
        shown = self.layer_index + (self.held if lifted else 0)
        top = self._look(shown) if shown < self.n_layers else None
        held = self._look(self.layer_index) if lifted else None
        grasping = self.index_inflated and self.thumb_inflated
        k = min(shown, self.n_layers - 1)
        corner = self.top_corner_xy(k)
        return View(
            corner_xy_m=corner,
            yaw_deg=self.yaw_deg,
            top_mm=self.top_mm()
            if shown == self.layer_index
            else float(self._heights_mm[min(shown, self.n_layers)]),
            curl_mm=float(self.layers.curl_mm[k]),
            top=top,
            held=held,
            hand_xy_m=self.pose.xyz[:2].copy() if grasping else None,
            hand_yaw_deg=self.pose.yaw_deg,
            hand_z_m=self.pose.z,
        )

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Colour (BGR) and depth of the full frame."""
        v = self.view()
        return self.renderer.color(v), self.renderer.depth(v)

    def render_depth_window(self, u0: int, v0: int, width: int, height: int) -> np.ndarray:
        """Depth of a pixel window only, with a fresh frame's noise (the fast mode's camera)."""
        return self.renderer.depth(self.view(), (u0, v0, width, height))

    # ------------------------------------------------------------ oracle
    def oracle_choice(self, slip_pose: Pose | None = None) -> tuple[int, np.ndarray, float]:
        """Best grid action from the hidden state: (selection, (dx, dz, dtheta), success probability).

        Scores every action of both granularities (shared.spaces) for a hand at slip_pose (default: now);
        prefers the fine space unless the coarse one is clearly better. A benchmark's upper bound.
        """
        pose = self.pose if slip_pose is None else slip_pose
        best: tuple[int, np.ndarray, float] | None = None
        st = self.top_state()
        for sel, grid in ((1, FINE), (0, COARSE)):
            xs, zs, ts = np.meshgrid(
                grid.x_mm.values(), grid.z_mm.values(), grid.theta_deg.values(), indexing="ij"
            )
            geo = self.grasp_geometry(pose, xs, zs, ts)
            p = ph.grasp_odds(st, geo).p_one
            i = int(np.argmax(p))
            cand = (sel, np.array([xs.flat[i], zs.flat[i], ts.flat[i]]), float(p.flat[i]))
            if best is None or cand[2] > best[2] + ORACLE_COARSE_MARGIN:
                best = cand
        assert best is not None
        return best

    def oracle_action(self, slip_pose: Pose | None = None) -> tuple[float, float, float]:
        """Best (dx_mm, dz_mm, dtheta_deg) from the hidden state, relative to a hand at slip_pose."""
        _, a, _ = self.oracle_choice(slip_pose)
        return float(a[0]), float(a[1]), float(a[2])

    # ------------------------------------------------------------ faults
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


def _ray_exit(p: np.ndarray, d: np.ndarray, w: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance (mm) along unit d from points p (stack frame, (..., 2)) to where the ray leaves the layer
    [-w, 0] x [-h, 0]; negative when the point is already past it. hit is False where the line misses it
    or the layer lies entirely ahead."""
    lo = np.array([-w, -h])
    hi = np.array([0.0, 0.0])
    t_lo = np.full(p.shape[:-1], -np.inf)
    t_hi = np.full(p.shape[:-1], np.inf)
    ok = np.ones(p.shape[:-1], dtype=bool)
    for ax in range(2):
        pa = p[..., ax]
        if abs(d[ax]) < 1e-12:
            ok &= (pa >= lo[ax]) & (pa <= hi[ax])
            continue
        ta, tb = (lo[ax] - pa) / d[ax], (hi[ax] - pa) / d[ax]
        t_lo = np.maximum(t_lo, np.minimum(ta, tb))
        t_hi = np.minimum(t_hi, np.maximum(ta, tb))
    hit = ok & (t_lo <= t_hi) & (t_lo <= 0.0)
    return np.where(hit, t_hi, np.nan), hit


__all__ = ["MATERIALS", "STACKS", "SimConfig", "SimWorld"]
