"""Arm contract: moves return the pose really commanded, clipped to the workspace, in the H convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hardware.arm.base import Arm, ArmConfig, Pose
from hardware.cell import Cell


def test_is_arm(cell: Cell) -> None:
    assert isinstance(cell.arm, Arm)


def test_move_to_returns_commanded_pose(cell: Cell) -> None:
    target = Pose((0.05, -0.02, 0.10), 30.0, 2.0)
    got = cell.arm.move_to(target)
    assert got == cell.arm.pose()
    assert np.allclose(got.position, target.position) and got.yaw_deg == pytest.approx(30.0)


def test_move_to_clips_to_workspace(cell: Cell) -> None:
    cfg = ArmConfig()
    got = cell.arm.move_to(Pose((5.0, -5.0, -1.0), 370.0, 90.0))
    assert np.allclose(got.position, [cfg.workspace_max[0], cfg.workspace_min[1], cfg.workspace_min[2]])
    assert got.theta_deg == cfg.theta_limits_deg[1]
    assert got.yaw_deg == pytest.approx(10.0)
    assert cell.arm.pose() == got


@pytest.mark.parametrize("yaw", [0.0, 90.0, -135.0])
def test_move_relative_in_fingertip_frame(cell: Cell, yaw: float) -> None:
    start = cell.arm.move_to(Pose((0.0, 0.0, 0.10), yaw, 0.0))
    got = cell.arm.move_relative(10.0, 5.0, 2.0)
    r = math.radians(yaw)
    expect = start.xyz + np.array([0.010 * math.cos(r), 0.010 * math.sin(r), -0.005])
    assert np.allclose(got.position, expect, atol=1e-9)
    assert got.theta_deg == pytest.approx(2.0) and got == cell.arm.pose()


def test_frame_is_right_handed() -> None:
    p = Pose((0, 0, 0), 37.0)
    assert np.allclose(np.cross(p.alpha(), p.beta()), p.gamma())


def test_move_relative_clips(cell: Cell) -> None:
    cell.arm.move_to(Pose((0.0, 0.0, 0.0)))
    assert cell.arm.move_relative(0.0, 100.0, 0.0).z == ArmConfig().workspace_min[2]


def test_home_and_stop(cell: Cell) -> None:
    cell.arm.move_to(Pose((0.1, 0.1, 0.1)))
    cell.arm.stop()
    assert cell.arm.home() == ArmConfig().home_pose() == cell.arm.pose()
