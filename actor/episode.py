"""One trial on a cell: slip, observe, choose granularity, choose the action, grasp, lift, judge.

Any exception leaves the cell safe (fingers deflated, arm stopped) and produces no episode: a half episode is
never stored.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from actor.slip import Slip, depth_crop, plan_slip
from hardware.arm.base import Pose
from hardware.camera.base import RGBDFrame
from hardware.cell import Cell, SceneInfo
from shared.messages import Episode, Mode, Observation, RewardReply, SceneTags, SlipInfo
from shared.policy import DualPolicy
from shared.spaces import OBS_BOUND, Selection, aux_inner, aux_outer, discretize, select

SLIP_STANDOFF_MM = 3.0
LIFT_MM = 50.0

RewardFn = Callable[[str, SceneInfo, int | None, np.ndarray], RewardReply | None]


@dataclass(frozen=True)
class Trial:
    """An episode plus what the actor shows and needs afterwards."""

    episode: Episode
    slip: Slip
    before: RGBDFrame
    after: RGBDFrame
    reset: bool


def _clip(a: np.ndarray) -> np.ndarray:
    return np.clip(np.asarray(a, dtype=np.float32), -OBS_BOUND, OBS_BOUND)


def sense(cell: Cell, frame: RGBDFrame, slip: Slip) -> dict[str, np.ndarray]:
    """The slip motion: approach with a 3 mm standoff, inflate the index finger, read touch and force."""
    yaw = slip.direction_deg
    target = Pose.at(
        slip.point_world + np.array([0.0, 0.0, SLIP_STANDOFF_MM / 1000.0]), yaw_deg=yaw, theta_deg=0.0
    )
    cell.arm.move_to(target)
    cell.hand.inflate("index")
    try:
        ind = cell.tactile_index.read().field
        thu = cell.tactile_thumb.read().field
        ft = cell.ft.read().values
    finally:
        cell.hand.deflate("index")
    return {
        "vis": _clip(depth_crop(frame, slip.u, slip.v)),
        "ind": _clip(np.transpose(ind, (2, 0, 1))),
        "thu": _clip(np.transpose(thu, (2, 0, 1))),
        "pro": _clip(ft),
    }


def run_trial(
    cell: Cell,
    policy: DualPolicy,
    *,
    cell_id: str,
    seq: int,
    mode: Mode,
    reward_fn: RewardFn,
) -> Trial:
    """Run one episode end to end; the caller spools the returned episode."""
    if policy.version is None:
        raise RuntimeError("no policy parameters loaded")
    started = time.time()
    episode_id = str(uuid.uuid4())
    scene = cell.scene()
    cell.arm.home()
    before = cell.camera.capture()
    slip = plan_slip(before, cell.hand_eye)
    sensed = sense(cell, before, slip)
    deterministic = mode is Mode.EVAL

    outer_obs = Observation.from_dict({**sensed, "aux": aux_outer()})
    outer_raw = policy.act("outer", outer_obs, deterministic)
    selection = select(float(outer_raw[0]))
    inner_obs = Observation.from_dict({**sensed, "aux": aux_inner(selection)})
    inner_raw = policy.act("inner", inner_obs, deterministic)
    command = discretize(inner_raw, selection)

    commanded_from = cell.arm.pose()
    after_move = cell.arm.move_relative(command.x_mm, command.z_mm, command.theta_deg)
    executed = _executed(commanded_from, after_move, command.as_array())
    cell.hand.inflate("both")
    cell.arm.move_relative(0.0, -LIFT_MM, 0.0)
    after = cell.camera.capture()
    reported = cell.reported_layers()
    reply = reward_fn(episode_id, scene, reported, after.color)
    cell.hand.deflate("both")
    cell.arm.home()

    episode = Episode(
        cell_id=cell_id,
        episode_id=episode_id,
        seq=seq,
        policy_version=policy.version,
        mode=mode,
        scene=SceneTags(scene.material, scene.stack_id, scene.tilt_deg, scene.layer_index),
        outer_obs=outer_obs,
        outer_raw=np.clip(outer_raw, -1.0, 1.0),
        selection=int(selection),
        inner_obs=inner_obs,
        inner_raw=np.clip(inner_raw, -1.0, 1.0),
        command=command.as_array(),
        executed=executed,
        reward=None if reply is None else reply.reward,
        layers_lifted=None if reply is None else reply.layers_lifted,
        started_at=started,
        finished_at=time.time(),
        slip=SlipInfo(
            slip.u, slip.v, slip.direction_deg, slip.affordance, slip.point_world.astype(np.float32)
        ),
        identity=None if reply is None else reply.identity,
        reward_confidence=None if reply is None else reply.confidence,
    )
    after_scene = cell.scene()
    reset = (reply is not None and reply.reset) or after_scene.layer_index >= after_scene.stack_layers
    return Trial(episode, slip, before, after, reset)


def _executed(start: Pose, end: Pose, command: np.ndarray) -> np.ndarray:
    """What the arm did in the fingertip frame, recovered from the poses it reports (clipping shows here)."""
    yaw = np.deg2rad(start.yaw_deg)
    d = np.array([end.x - start.x, end.y - start.y, end.z - start.z]) * 1000.0
    along_alpha = float(d[0] * np.cos(yaw) + d[1] * np.sin(yaw))
    return np.array(
        [along_alpha, -float(d[2]), end.theta_deg - start.theta_deg, command[3]], dtype=np.float32
    )


__all__ = ["Selection", "Trial", "run_trial", "sense"]
