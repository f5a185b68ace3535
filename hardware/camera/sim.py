"""Simulated downward RGB-D camera rendering the world's stack."""

from __future__ import annotations

from hardware.camera.base import CameraConfig, Intrinsics, RGBDFrame
from hardware.sim.world import SimWorld


class SimCamera:
    """Renders the world; injected timeouts raise SensorTimeout like a real missed frame."""

    def __init__(self, cfg: CameraConfig, world: SimWorld) -> None:
        self.intrinsics: Intrinsics = cfg.intrinsics()
        self.world = world

    def capture(self) -> RGBDFrame:
        self.world.check_camera()
        color, depth = self.world.render()
        self.world.advance(1 / 30)
        return RGBDFrame(color, depth, self.intrinsics, self.world.t)

    def close(self) -> None:
        pass
