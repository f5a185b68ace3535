"""Simulated arm: moves are instantaneous in real time, timed in simulated time, clipped to the workspace."""

from __future__ import annotations

from hardware.arm.base import ArmConfig, Pose
from hardware.sim.world import SimWorld


class SimArm:
    """Arm whose pose is the world's hand pose."""

    def __init__(self, cfg: ArmConfig, world: SimWorld) -> None:
        self.cfg = cfg
        self.world = world
        world.place(cfg.clip(cfg.home_pose()))

    def pose(self) -> Pose:
        return self.world.pose

    def move_to(self, pose: Pose) -> Pose:
        target = self.cfg.clip(pose)
        self.world.set_pose(target)
        return target

    def move_relative(self, dx_mm: float, dz_mm: float, dtheta_deg: float) -> Pose:
        return self.move_to(self.world.pose.moved(dx_mm, dz_mm, dtheta_deg))

    def stop(self) -> None:
        self.world.stop_arm()

    def home(self) -> Pose:
        return self.move_to(self.cfg.home_pose())

    def close(self) -> None:
        self.stop()
