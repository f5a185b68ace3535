"""Gymnasium environment over the simulated cell: one step per episode, the paper's observation sizes.

``reset`` runs the slip motion of the actor's trial (home, look, slip with a 3 mm standoff, read touch and
force) and returns the observation; ``step`` takes the action, grasps, lifts and returns the reward (1 for
exactly one layer) with ``terminated=True``. Observation: Dict(vis (1,40,40) depth crop in mm relative to
the slip point, ind/thu (3,25,25) fingertip deformation fields, pro (6,) F/T in H, aux (2,)), built exactly
as actor.episode.sense does. Action (default): Box(-1, 1, (5,)) = outer raw (its sign selects coarse < 0 /
fine >= 0) followed by the inner raw (x, z, theta, Omega), mapped by shared.spaces.discretize; with
``selection`` fixed, the action is the inner raw (4,) alone and aux is (selection, 1). For a dual-loop
learner, hardware.sim.trial.SimTrialRunner.run(outer_fn, inner_fn) runs both loops of one trial.
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium as gym
import numpy as np

from hardware.sim.trial import Obs, SimTrialRunner, TrialResult
from hardware.sim.world import SimConfig
from shared.spaces import (
    Selection,
    aux_inner,
    aux_outer,
    discretize,
    inner_action_space,
    observation_space,
    select,
)

ENV_ID = "ltdom/SimGrasp-v0"


class SimGraspEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """One trial per episode on a simulated cell (see the module docstring for the semantics)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}  # noqa: RUF012 (gymnasium's convention)

    def __init__(
        self,
        material: str = "book",
        tilt_deg: float = 0.0,
        seed: int | None = None,
        render: bool = False,
        selection: Selection | int | None = None,
        size: Literal["small", "medium", "large"] = "medium",
        stack_layers: int | None = None,
        realtime: bool = False,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        self.sim_kwargs: dict[str, Any] = {
            "material": material,
            "tilt_deg": tilt_deg,
            "size": size,
            "stack_layers": stack_layers,
            "time_scale": 1.0 if realtime else 0.0,
        }
        SimConfig(**self.sim_kwargs)  # validate now: a bad material fails at construction
        self.render_frames = render or render_mode == "rgb_array"
        self.render_mode = render_mode
        self.selection = None if selection is None else Selection(int(selection))
        self.observation_space = observation_space()  # type: ignore[assignment]
        self.action_space = (
            gym.spaces.Box(-1.0, 1.0, shape=(5,), dtype=np.float32)
            if self.selection is None
            else inner_action_space()
        )
        self._seed = 0 if seed is None else int(seed)
        self._runner: SimTrialRunner | None = None
        self._obs: Obs | None = None
        self._last: TrialResult | None = None

    def _build(self, seed: int) -> None:
        if self._runner is not None:
            self._runner.close()
        cfg = SimConfig(seed=seed, **self.sim_kwargs)
        self._runner = SimTrialRunner(cfg, cell_id="gym", render=self.render_frames)

    @property
    def runner(self) -> SimTrialRunner:
        if self._runner is None:
            self._build(self._seed)
        assert self._runner is not None
        return self._runner

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self._build(int(seed))
        sensed, plan, before = self.runner.observe()
        aux = aux_outer() if self.selection is None else aux_inner(self.selection)
        self._obs = {**sensed, "aux": aux}
        w = self.runner.world
        obs = {k: v.copy() for k, v in self._obs.items()}
        info = {"layer_index": w.layer_index, "material": w.cfg.material, "slip_uv": (plan.u, plan.v)}
        if before is not None:
            info["before_color"] = before.color
        return obs, info

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if self.selection is None:
            if a.shape != (5,):
                raise ValueError(f"action must have 5 values (outer + inner), got {a.shape}")
            sel, inner = select(float(a[0])), a[1:]
        else:
            if a.shape != (4,):
                raise ValueError(f"action must have 4 values (inner), got {a.shape}")
            sel, inner = self.selection, a
        res = self.runner.execute(discretize(np.clip(inner, -1.0, 1.0), sel), sel)
        self._last = res
        info = {
            "layers": res.layers,
            "selection": int(sel),
            "command": res.command,
            "layer_index": res.layer_index,
            "identity_before": res.identity_before,
            "identity_after": res.identity_after,
            "is_success": res.layers == 1,
        }
        obs = {k: v.copy() for k, v in self._obs.items()}  # the terminal observation, fresh arrays
        self._obs = None
        return obs, res.reward, True, False, info

    def render(self) -> np.ndarray | None:
        """The frame after the last grasp as RGB, when rendering is on."""
        if self._last is None or self._last.after is None:
            return None
        return np.ascontiguousarray(self._last.after.color[..., ::-1])

    def close(self) -> None:
        if self._runner is not None:
            self._runner.close()
            self._runner = None


def make_env(
    material: str = "book",
    tilt_deg: float = 0.0,
    seed: int | None = None,
    render: bool = False,
    selection: Selection | int | None = None,
    **kwargs: Any,
) -> SimGraspEnv:
    """A simulated-cell environment for fast training (no rendering unless render=True)."""
    return SimGraspEnv(
        material=material, tilt_deg=tilt_deg, seed=seed, render=render, selection=selection, **kwargs
    )


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="hardware.gym_env:SimGraspEnv")

__all__ = ["ENV_ID", "SimGraspEnv", "make_env"]
