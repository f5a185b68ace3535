"""Fast trials on a simulated cell: the actor's exact sequence, without rendering unless asked.

SimTrialRunner drives the cell's own devices (so clipping, valve timing and faults are the real sim's) in
the order of hardware.cell's documented trial. Only the camera differs in fast mode: instead of rendering a
640x480 frame and running a slip module on it, the geometric slip planner takes the pixel 12 px inside the
top layer's upper-right corner along the diagonal (the classical stand-in the actor used before its slip
network), reads the 5x5 median depth there and slips along +x (yaw 0); it renders just the 40x40 depth
window around the slip pixel, with the same noise model as a full frame. sense() builds the observation as
actor.episode.sense does (channel-first, mm, clipped). In render mode a caller may pass the actor's own
slip module (``planner=actor.slip.plan_slip``) for exact parity; hardware never imports actor itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from hardware.arm.base import Pose
from hardware.camera.base import RGBDFrame
from hardware.cell import Cell
from hardware.sim.identity import layer_identity
from hardware.sim.world import SimConfig, SimWorld
from shared.spaces import OBS_BOUND, Command, Selection, aux_inner, aux_outer, discretize, select

SLIP_INSET_PX = 12
SLIP_STANDOFF_MM = 3.0
LIFT_MM = 50.0
CROP_PX = 40

Obs = dict[str, np.ndarray]
Planner = Callable[[RGBDFrame, np.ndarray], object]
"""frame, hand_eye -> an object with u, v, direction_deg, point_world (actor.slip.plan_slip fits)."""
OuterFn = Callable[[Obs], np.ndarray]
InnerFn = Callable[[Obs], np.ndarray]
HeightSource = Literal["depth", "pre_measured", "true"]


@dataclass(frozen=True)
class SlipPlan:
    """The slip pixel, its world point (from the depth reading) and the slip direction."""

    u: int
    v: int
    point_world: np.ndarray
    direction_deg: float


@dataclass
class TrialResult:
    """One trial's outcome and what the reward service would be shown."""

    layers: int
    reward: float
    selection: int | None
    command: np.ndarray
    layer_index: int
    identity_before: str | None
    identity_after: str | None
    before: RGBDFrame | None = None
    after: RGBDFrame | None = None
    info: dict[str, float] = field(default_factory=dict)


def _clip_obs(a: np.ndarray) -> np.ndarray:
    return np.clip(np.asarray(a, dtype=np.float32), -OBS_BOUND, OBS_BOUND)


def corner_pixel(world: SimWorld) -> tuple[int, int]:
    """The top layer's pixel that maximises u - v (what a colour segmentation's mask gives), integer."""
    top_m = world.top_mm() / 1000.0
    w, h = world.size_mm
    best: tuple[float, float] | None = None
    for xs, ys in ((0.0, 0.0), (-w, 0.0), (-w, -h), (0.0, -h)):
        xy = world.stack_to_world(xs, ys)
        u, v = world.project_world(np.array([xy[0], xy[1], top_m]))
        if best is None or u - v > best[0] - best[1]:
            best = (u, v)
    assert best is not None
    return math.floor(best[0]), math.ceil(best[1])


def slip_pixel(world: SimWorld) -> tuple[int, int]:
    cu, cv = corner_pixel(world)
    intr = world.intrinsics
    return int(np.clip(cu - SLIP_INSET_PX, 0, intr.width - 1)), int(
        np.clip(cv + SLIP_INSET_PX, 0, intr.height - 1)
    )


def depth_window(world: SimWorld, u: int, v: int, size: int = CROP_PX) -> np.ndarray:
    """The size x size depth crop centred on (u, v) like actor.slip.depth_crop (edge-padded), metres."""
    intr = world.intrinsics
    half = size // 2
    u0, v0 = max(u - half, 0), max(v - half, 0)
    u1, v1 = min(u - half + size, intr.width), min(v - half + size, intr.height)
    win = world.render_depth_window(u0, v0, u1 - u0, v1 - v0)
    pad = ((v0 - (v - half), (v - half + size) - v1), (u0 - (u - half), (u - half + size) - u1))
    return np.pad(win, pad, mode="edge") if any(p for pp in pad for p in pp) else win


def plan_from_depth(world: SimWorld, u: int, v: int, crop: np.ndarray) -> SlipPlan:
    """5x5 median depth at the slip pixel, deprojected and taken to the world through hand_eye."""
    half = crop.shape[0] // 2
    patch = crop[half - 2 : half + 3, half - 2 : half + 3]
    valid = patch[np.isfinite(patch) & (patch > 0)]
    depth = float(np.median(valid))
    p_cam = world.intrinsics.deproject(u, v, depth)
    p_world = (world.hand_eye() @ np.append(p_cam, 1.0))[:3]
    return SlipPlan(u, v, p_world, 0.0)


def crop_mm(crop: np.ndarray) -> np.ndarray:
    """(1, 40, 40) mm relative to the centre, as actor.slip.depth_crop returns it."""
    half = crop.shape[0] // 2
    centre = float(crop[half, half])
    rel = np.where(np.isfinite(crop), (crop.astype(np.float64) - centre) * 1000.0, 0.0)
    return rel[None, ...].astype(np.float32)


def grid_raw(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Raw policy output in [-1, 1] that discretize() maps onto the given grid values."""
    return np.clip(-1.0 + 2.0 * (np.asarray(values) - lo) / (hi - lo), -1.0, 1.0)


class SimTrialRunner:
    """Runs trials on one simulated cell; ``render`` also produces the full before/after frames."""

    def __init__(
        self,
        cfg: SimConfig | None = None,
        *,
        cell_id: str = "sim0",
        render: bool = False,
        planner: Planner | None = None,
    ) -> None:
        from hardware.factory import CellConfig, build_cell

        self.cfg = cfg or SimConfig()
        self.cell: Cell = build_cell(CellConfig(sim=self.cfg), cell_id)
        src = self.cell.scene_source
        assert isinstance(src, SimWorld)
        self.world: SimWorld = src
        self.render = render or planner is not None
        self.planner = planner
        self.trials = 0

    def close(self) -> None:
        self.cell.close()

    def __enter__(self) -> SimTrialRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- phases
    def look(self) -> tuple[SlipPlan, np.ndarray, RGBDFrame | None]:
        """Home, capture, plan the slip: (plan, raw depth crop in metres, full frame if rendering)."""
        cell, w = self.cell, self.world
        cell.arm.home()
        if self.render:
            frame = cell.camera.capture()
            if self.planner is not None:
                sp = self.planner(frame, cell.hand_eye)
                u, v = int(sp.u), int(sp.v)  # type: ignore[attr-defined]
                pad = np.pad(frame.depth, CROP_PX // 2, mode="edge")
                crop = pad[v : v + CROP_PX, u : u + CROP_PX]
                point = np.asarray(sp.point_world, dtype=np.float64)  # type: ignore[attr-defined]
                return SlipPlan(u, v, point, float(sp.direction_deg)), crop, frame  # type: ignore[attr-defined]
            u, v = slip_pixel(w)
            h = CROP_PX // 2
            pad = np.pad(frame.depth, h, mode="edge")
            crop = pad[v : v + CROP_PX, u : u + CROP_PX]
            return plan_from_depth(w, u, v, crop), crop, frame
        w.check_camera()
        u, v = slip_pixel(w)
        crop = depth_window(w, u, v)
        w.advance(1 / 30)
        return plan_from_depth(w, u, v, crop), crop, None

    def slip_pose(self, plan: SlipPlan, height: HeightSource = "depth") -> Pose:
        """Hand above the slip point at the 3 mm standoff, from the depth reading or another height source."""
        p = plan.point_world.copy()
        if height == "pre_measured":
            p[2] = self.world.pre_measured_mm() / 1000.0
        elif height == "true":
            p[2] = float(self.world.surface_mm_at(p[:2])) / 1000.0
        return Pose.at(p + np.array([0.0, 0.0, SLIP_STANDOFF_MM / 1000.0]), yaw_deg=plan.direction_deg)

    def sense(self, plan: SlipPlan, crop: np.ndarray) -> Obs:
        """The slip motion: go to the standoff, inflate the index, read touch and force, deflate."""
        cell = self.cell
        cell.arm.move_to(self.slip_pose(plan))
        cell.hand.inflate("index")
        try:
            ind = cell.tactile_index.read().field
            thu = cell.tactile_thumb.read().field
            ft = cell.ft.read().values
        finally:
            cell.hand.deflate("index")
        return {
            "vis": _clip_obs(crop_mm(crop)),
            "ind": _clip_obs(np.transpose(ind, (2, 0, 1))),
            "thu": _clip_obs(np.transpose(thu, (2, 0, 1))),
            "pro": _clip_obs(ft),
        }

    def grasp(
        self, dx_mm: float, dz_mm: float, dtheta_deg: float, selection: int | None = None
    ) -> TrialResult:
        """From the hand's current (slip) pose: move, close, lift, look, release, home, recycle when empty."""
        cell, w = self.cell, self.world
        k = w.layer_index
        before_id = layer_identity(w.stack_id, w.layer_kind(k), k) if k < w.n_layers else None
        cell.arm.move_relative(dx_mm, dz_mm, dtheta_deg)
        cell.hand.inflate("both")
        force = w.grasp_force_n
        cell.arm.move_relative(0.0, -LIFT_MM, 0.0)
        after = cell.camera.capture() if self.render else None
        held = cell.reported_layers() or 0
        shown = k + held
        after_id = layer_identity(w.stack_id, w.layer_kind(shown), shown) if shown < w.n_layers else None
        cell.hand.deflate("both")
        cell.arm.home()
        if w.layer_index >= w.n_layers:
            cell.recycler.reset()
        self.trials += 1
        return TrialResult(
            layers=held,
            reward=1.0 if held == 1 else 0.0,
            selection=selection,
            command=np.array([dx_mm, dz_mm, dtheta_deg], dtype=np.float32),
            layer_index=k,
            identity_before=before_id,
            identity_after=after_id,
            after=after,
            info={"grasp_force_n": force},
        )

    # -- whole trials
    def observe(self) -> tuple[Obs, SlipPlan, RGBDFrame | None]:
        plan, crop, frame = self.look()
        return self.sense(plan, crop), plan, frame

    def execute(self, command: Command, selection: Selection) -> TrialResult:
        return self.grasp(command.x_mm, command.z_mm, command.theta_deg, int(selection))

    def run(
        self, outer_policy_fn: OuterFn, inner_policy_fn: InnerFn
    ) -> tuple[Obs, np.ndarray, Obs, np.ndarray, float, dict[str, object]]:
        """One dual-loop trial like actor.episode.run_trial: (outer_obs, outer_raw, inner_obs, inner_raw, reward, info)."""
        sensed, plan, before = self.observe()
        outer_obs = {**sensed, "aux": aux_outer()}
        outer_raw = np.clip(np.asarray(outer_policy_fn(outer_obs), dtype=np.float32).reshape(1), -1, 1)
        selection = select(float(outer_raw[0]))
        inner_obs = {**sensed, "aux": aux_inner(selection)}
        inner_raw = np.clip(np.asarray(inner_policy_fn(inner_obs), dtype=np.float32).reshape(4), -1, 1)
        res = self.execute(discretize(inner_raw, selection), selection)
        res.before = before
        info: dict[str, object] = {
            "layers": res.layers,
            "selection": int(selection),
            "command": res.command,
            "layer_index": res.layer_index,
            "identity_before": res.identity_before,
            "identity_after": res.identity_after,
            "material": self.world.cfg.material,
            "slip_uv": (plan.u, plan.v),
            "result": res,
        }
        return outer_obs, outer_raw, inner_obs, inner_raw, res.reward, info

    def run_blind(
        self, action: Callable[[SimWorld, Pose], tuple[float, float, float]], height: HeightSource = "depth"
    ) -> TrialResult:
        """A trial without sensing: place the hand as the slip would and apply action(world, slip_pose)."""
        w = self.world
        self.cell.arm.home()
        u, v = slip_pixel(w)
        if height == "depth":
            crop = depth_window(w, u, v, size=6)
            plan = plan_from_depth(w, u, v, crop)
        else:  # the corner pixel still comes from the camera; the height from elsewhere
            p_cam = w.intrinsics.deproject(u, v, w.cfg.camera_height_m - w.top_mm() / 1000.0)
            plan = SlipPlan(u, v, (w.hand_eye() @ np.append(p_cam, 1.0))[:3], 0.0)
        slip = self.cell.arm.move_to(self.slip_pose(plan, height))
        dx, dz, dt = action(w, slip)
        return self.grasp(dx, dz, dt)


def random_action(rng: np.random.Generator) -> Callable[[SimWorld, Pose], tuple[float, float, float]]:
    """Uniform over the coarse grid, through discretize() (as a random inner policy in the coarse space)."""

    def act(_: SimWorld, __: Pose) -> tuple[float, float, float]:
        c = discretize(rng.uniform(-1.0, 1.0, 4), Selection.COARSE)
        return c.x_mm, c.z_mm, c.theta_deg

    return act


def fixed_action(cmd: tuple[float, float, float]) -> Callable[[SimWorld, Pose], tuple[float, float, float]]:
    def act(_: SimWorld, __: Pose) -> tuple[float, float, float]:
        return cmd

    return act


def oracle_policy(w: SimWorld, slip: Pose) -> tuple[float, float, float]:
    return w.oracle_action(slip)


__all__ = [
    "SimTrialRunner",
    "SlipPlan",
    "TrialResult",
    "corner_pixel",
    "fixed_action",
    "oracle_policy",
    "plan_from_depth",
    "random_action",
    "slip_pixel",
]
