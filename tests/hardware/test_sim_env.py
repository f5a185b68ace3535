"""Gymnasium environment and fast trial runner: checkers, semantics, and parity with the actor's pipeline."""

from __future__ import annotations

import warnings

import cv2
import gymnasium as gym
import numpy as np
import pytest

from actor.slip import depth_crop, plan_slip
from hardware.camera.base import RGBDFrame
from hardware.gym_env import ENV_ID, make_env
from hardware.sim import trial as tr
from hardware.sim.world import SimConfig
from shared.spaces import OBS_SHAPES, Selection


def test_gymnasium_checker() -> None:
    from gymnasium.utils.env_checker import check_env

    env = make_env(material="winter_fabric", seed=3)
    check_env(env, skip_render_check=True)
    env.close()


def test_sb3_checker() -> None:
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # float observations that look like images: intended (shared.spaces)
        check_env(make_env(seed=1), warn=True)


def test_registered_and_semantics() -> None:
    env = gym.make(ENV_ID, material="book", tilt_deg=30.0)
    obs, info = env.reset(seed=0)
    assert {k: v.shape for k, v in obs.items()} == OBS_SHAPES
    assert np.array_equal(obs["aux"], [0.0, 0.0])
    _, reward, terminated, truncated, info = env.step(np.zeros(5, dtype=np.float32))
    assert terminated and not truncated and reward in (0.0, 1.0)
    assert info["selection"] == int(Selection.FINE) and info["layers"] >= 0
    inner = make_env(selection=Selection.COARSE, seed=0)
    obs, _ = inner.reset()
    assert inner.action_space.shape == (4,) and np.array_equal(obs["aux"], [0.0, 1.0])
    with pytest.raises(ValueError):
        inner.step(np.zeros(5))
    with pytest.raises(ValueError):
        make_env(material="cardboard")


def test_runner_dual_loop() -> None:
    with tr.SimTrialRunner(SimConfig(material="winter_fabric", seed=4)) as r:
        outer_obs, outer_raw, inner_obs, inner_raw, reward, info = r.run(
            lambda o: np.array([-0.5]), lambda o: np.array([0.0, 0.0, -1.0, 1.0])
        )
    assert outer_raw.shape == (1,) and inner_raw.shape == (4,)
    assert np.array_equal(outer_obs["aux"], [0.0, 0.0]) and np.array_equal(inner_obs["aux"], [0.0, 1.0])
    assert np.array_equal(outer_obs["ind"], inner_obs["ind"])
    assert info["selection"] == 0 and reward == float(info["layers"] == 1)


def _corner_rule(frame: RGBDFrame) -> tuple[int, int]:
    """The classical stand-in slip rule on the image: largest bright region, its max(u - v) pixel, 12 px in."""
    grey = cv2.cvtColor(frame.color, cv2.COLOR_BGR2GRAY)
    _, th = cv2.threshold(grey, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    _n, labels, stats, _ = cv2.connectedComponentsWithStats(th, connectivity=8)
    mask = labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    vs, us = np.nonzero(mask)
    i = int(np.argmax(us.astype(np.int64) - vs))
    return int(us[i]) - tr.SLIP_INSET_PX, int(vs[i]) + tr.SLIP_INSET_PX


def test_fast_planner_matches_the_image() -> None:
    """The geometric slip pixel and crop of fast mode agree with the same rule applied to the rendered frame."""
    for material in ("book", "winter_fabric", "towel"):
        with tr.SimTrialRunner(SimConfig(material=material, seed=5, stack_yaw_deg=6.0), render=True) as r:
            w = r.world
            for _ in range(3):
                frame = r.cell.camera.capture()
                u, v = tr.slip_pixel(w)
                ui, vi = _corner_rule(frame)
                assert abs(ui - u) <= 1 and abs(vi - v) <= 1, (material, ui, vi, u, v)
                ours = tr.crop_mm(tr.depth_window(w, u, v))
                theirs = depth_crop(frame, u, v)
                # Same geometry, independent noise: the stack's step shows in both at the same place.
                assert np.mean(np.abs(ours - theirs) > 3.0 + 3 * w.mat.depth_noise_mm) < 0.05
                w._new_episode()


@pytest.mark.slow
def test_runner_with_the_actors_slip_module() -> None:
    with tr.SimTrialRunner(SimConfig(material="book", seed=6), planner=plan_slip) as r:
        _, _, inner_obs, _, reward, info = r.run(lambda o: np.array([0.5]), lambda o: np.zeros(4))
    assert {k: v.shape for k, v in inner_obs.items()} == OBS_SHAPES and reward in (0.0, 1.0)
    assert info["result"].after is not None  # type: ignore[attr-defined]


def test_fast_mode_is_faster_than_rendering() -> None:
    import time

    def timed(render: bool, n: int) -> float:
        with tr.SimTrialRunner(SimConfig(material="book", seed=0), render=render) as r:
            t = time.perf_counter()
            for _ in range(n):
                r.run(lambda o: np.array([0.3]), lambda o: np.zeros(4))
            return (time.perf_counter() - t) / n

    assert timed(False, 40) * 3 < timed(True, 8)
