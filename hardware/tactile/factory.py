"""Pick the Tactile implementation from its config; real drivers are imported only inside their branch."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hardware.tactile.base import Finger, Tactile, TactileConfig

if TYPE_CHECKING:
    from hardware.sim.world import SimWorld


def make_tactile(cfg: TactileConfig, world: SimWorld | None, finger: Finger) -> Tactile:
    """Build the device; the sim needs the cell's shared SimWorld."""
    if cfg.kind == "sim":
        from hardware.tactile.sim import SimTactile

        if world is None:
            raise ValueError("a sim tactile needs the cell's SimWorld")
        return SimTactile(cfg, world, finger)
    raise ValueError(f"unknown tactile kind {cfg.kind!r}")
