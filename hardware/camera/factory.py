"""Pick the Camera implementation from its config; real drivers are imported only inside their branch."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hardware.camera.base import Camera, CameraConfig

if TYPE_CHECKING:
    from hardware.sim.world import SimWorld


def make_camera(cfg: CameraConfig, world: SimWorld | None) -> Camera:
    """Build the device; the sim needs the cell's shared SimWorld."""
    if cfg.kind == "sim":
        from hardware.camera.sim import SimCamera

        if world is None:
            raise ValueError("a sim camera needs the cell's SimWorld")
        return SimCamera(cfg, world)
    raise ValueError(f"unknown camera kind {cfg.kind!r}")
