"""UR5 driver over the scripted ur_rtde stand-in: frames, TCP, limits, safety stops, recovery, reconnection."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pydantic import ValidationError

from hardware.arm.base import Pose, UR5Config
from hardware.arm.ur5 import UR5Arm
from hardware.errors import HardwareError, SafetyStop
from hardware.fakes.ur_rtde import FakeURRobot
from hardware.geometry import (
    invert,
    matrix_to_pose,
    matrix_to_rotvec,
    matrix_to_ur,
    pose_to_matrix,
    rotvec_to_matrix,
    ur_to_matrix,
)

TCP = (0.01, 0.02, 0.19, 0.0, 0.0, 0.2)
WORLD = (0.05, -0.45, -0.02, 0.0, 0.0, 0.3)


def make(robot: FakeURRobot | None = None, **over: object) -> tuple[UR5Arm, FakeURRobot]:
    fields: dict[str, object] = {"protective_stop_wait_s": 0.0, "reconnect_wait_s": 0.0, **over}
    cfg = UR5Config(host="127.0.0.1", tcp_offset=TCP, world_in_base=WORLD, **fields)  # type: ignore[arg-type]
    robot = robot if robot is not None else FakeURRobot(unlock_wait_s=0.0)
    return UR5Arm(cfg, backend=robot), robot


def test_rotvec_round_trip_including_pi() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        v = axis * rng.uniform(0, math.pi)
        assert np.allclose(
            rotvec_to_matrix(matrix_to_rotvec(rotvec_to_matrix(v))), rotvec_to_matrix(v), atol=1e-9
        )
    flip = rotvec_to_matrix([math.pi, 0, 0])
    assert np.allclose(rotvec_to_matrix(matrix_to_rotvec(flip)), flip, atol=1e-9)


def test_pose_matrix_is_the_h_frame() -> None:
    for yaw, theta in ((0.0, 0.0), (37.0, 4.0), (-120.0, -9.0)):
        p = Pose((0.1, -0.2, 0.3), yaw, theta)
        t = pose_to_matrix(p)
        if theta == 0.0:  # columns are alpha, beta, gamma of hardware.arm.base
            assert np.allclose(t[:3, :3], np.column_stack([p.alpha(), p.beta(), p.gamma()]))
        back = matrix_to_pose(t)
        assert (
            np.allclose(back.xyz, p.xyz)
            and back.yaw_deg == pytest.approx(yaw)
            and back.theta_deg == pytest.approx(theta)
        )
    # positive theta lowers the index side: the thumb (at +alpha) rises
    assert (pose_to_matrix(Pose((0, 0, 0), 0.0, 5.0))[:3, 0])[2] > 0


def test_tcp_set_at_start_and_poses_in_the_base_frame() -> None:
    arm, robot = make()
    assert robot.tcp == list(TCP) and "setTcp" in robot.calls
    target = Pose((0.05, -0.02, 0.10), 30.0, 2.0)
    assert arm.move_to(target) == target == arm.pose()
    # the robot really holds the fingertip (TCP) where W says, and its flange a TCP offset behind
    tcp_in_base = ur_to_matrix(robot.tcp_pose())
    assert np.allclose(tcp_in_base, ur_to_matrix(WORLD) @ pose_to_matrix(target), atol=1e-9)
    assert np.allclose(robot.flange, tcp_in_base @ invert(ur_to_matrix(TCP)), atol=1e-9)
    assert np.allclose(arm.flange_in_base(), robot.flange, atol=1e-9)


def test_relative_moves_in_the_fingertip_frame_seen_from_the_base() -> None:
    arm, robot = make()
    arm.move_to(Pose((0.0, 0.0, 0.10), 90.0))
    before = np.array(robot.tcp_pose()[:3])
    arm.move_relative(10.0, 5.0, 0.0)  # 10 mm along alpha (= world +y at yaw 90), 5 mm down
    moved = np.array(robot.tcp_pose()[:3]) - before
    assert np.allclose(moved, ur_to_matrix(WORLD)[:3, :3] @ [0.0, 0.010, -0.005], atol=1e-9)


def test_speed_and_acceleration_limits() -> None:
    arm, robot = make(speed_m_s=0.2, acceleration_m_s2=0.8)
    seen: list[tuple[float, float]] = []
    original = robot.move_l

    def spy(pose: list[float], speed: float, accel: float, asynchronous: bool) -> bool:
        seen.append((speed, accel))
        return original(pose, speed, accel, asynchronous)

    robot.move_l = spy  # type: ignore[method-assign]
    arm.home()
    assert seen == [(0.2, 0.8)]
    with pytest.raises(ValidationError, match="max_speed_m_s"):
        UR5Config(host="x", tcp_offset=TCP, world_in_base=WORLD, speed_m_s=0.5)
    with pytest.raises(ValidationError):
        UR5Config(host="x", tcp_offset=TCP, world_in_base=WORLD, acceleration_m_s2=10.0)


def test_workspace_box_clips_every_command() -> None:
    arm, robot = make(workspace_min=(-0.1, -0.1, 0.0), workspace_max=(0.1, 0.1, 0.2))
    got = arm.move_to(Pose((1.0, -1.0, -1.0)))
    assert got.position == (0.1, -0.1, 0.0)
    assert np.allclose(arm.to_world(robot.tcp_pose()).xyz, got.xyz)


def test_protective_stop_returns_false_and_is_recovered_with_the_documented_sequence() -> None:
    arm, robot = make()
    arm.home()
    robot.protective_stop_on_move(1, at=0.4)
    with pytest.raises(SafetyStop) as err:
        arm.move_to(Pose((0.1, 0.0, 0.25)))
    assert err.value.reason == "protective_stop"
    assert robot.protective_stop and not robot.program_running
    # a raw command in a protective stop returns False, as ur_rtde's do
    assert robot.control("", 0).moveL(robot.tcp_pose(), 0.1, 0.5, False) is False
    stopped_at = arm.measured_pose()
    assert 0.0 < stopped_at.x < 0.1  # it stopped part way
    robot.calls.clear()
    robot.restart_script()  # the controller also forgot the TCP
    assert arm.move_to(Pose((0.1, 0.0, 0.25))).x == pytest.approx(0.1)
    seq = [
        c
        for c in robot.calls
        if c in ("closeSafetyPopup", "unlockProtectiveStop", "reuploadScript", "setTcp", "moveL")
    ]
    assert seq == ["closeSafetyPopup", "unlockProtectiveStop", "reuploadScript", "setTcp", "moveL"]
    assert robot.tcp == list(TCP) and arm.recoveries == 1


def test_recovery_waits_the_ur_minimum_and_can_be_switched_off() -> None:
    robot = FakeURRobot(unlock_wait_s=0.3)
    arm, _ = make(robot, protective_stop_wait_s=0.3)
    robot.trigger_protective_stop()
    t0 = time.monotonic()
    arm.home()  # would raise if unlocked too early
    assert time.monotonic() - t0 >= 0.25
    off, r2 = make(auto_recover=False)
    r2.trigger_protective_stop()
    with pytest.raises(SafetyStop, match="auto_recover is off"):
        off.home()


def test_repeated_protective_stops_need_an_operator() -> None:
    arm, robot = make(max_auto_recoveries=1)
    robot.protective_stop_on_move(1)
    with pytest.raises(SafetyStop):
        arm.home()
    robot.protective_stop_on_move(1)
    with pytest.raises(SafetyStop):
        arm.home()  # recovered once, then stopped again
    with pytest.raises(SafetyStop, match="operator"):
        arm.home()


def test_emergency_stop_is_never_recovered_automatically() -> None:
    arm, robot = make()
    robot.emergency_stop()
    with pytest.raises(SafetyStop) as err:
        arm.home()
    assert err.value.reason == "emergency_stop" and "unlockProtectiveStop" not in robot.calls
    arm.stop()  # stopping a stopped robot is harmless


def test_reconnection_re_applies_the_tcp() -> None:
    arm, robot = make()
    arm.home()
    robot.drop_connection()
    target = Pose((0.02, 0.03, 0.2), 15.0)
    assert arm.move_to(target) == target
    assert arm.reconnects == 1 and robot.tcp == list(TCP)
    assert np.allclose(arm.to_world(robot.tcp_pose()).xyz, target.xyz)


def test_a_tcp_reset_on_the_controller_is_noticed_before_moving() -> None:
    arm, robot = make()
    robot.restart_script()
    assert robot.tcp != list(TCP)
    arm.move_to(Pose((0.0, 0.0, 0.2)))
    assert robot.tcp == list(TCP)
    assert np.allclose(arm.to_world(robot.tcp_pose()).xyz, [0.0, 0.0, 0.2])


def test_unreachable_controller_gives_up_with_a_clear_error() -> None:
    arm, robot = make(reconnect_attempts=2)
    robot.drop_connection(network_down=True)
    with pytest.raises(HardwareError, match="2 reconnection attempts failed"):
        arm.home()
    robot.restore_network()
    assert arm.home() == arm.cfg.home_pose()
    with pytest.raises(HardwareError, match="cannot connect"):
        down = FakeURRobot()
        down.network_down = True
        make(down)


def test_tracking_error_is_not_hidden_by_pose() -> None:
    arm, robot = make()
    target = arm.move_to(Pose((0.0, 0.0, 0.2)))
    assert arm.pose() == target
    robot.tracking_error_m = np.array([0.003, 0.0, 0.0])  # 3 mm off: beyond arrive_tol_mm
    assert arm.pose() != target and abs(arm.pose().x - target.x) > 0.002
    assert matrix_to_ur(np.eye(4)) == [0.0] * 6
