"""Pick the Hand implementation from its config; real drivers are imported only inside their branch."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hardware.hand.base import Hand, HandConfig

if TYPE_CHECKING:
    from hardware.sim.world import SimWorld


def make_hand(cfg: HandConfig, world: SimWorld | None) -> Hand:
    """Build the device; the sim needs the cell's shared SimWorld."""
    if cfg.kind == "sim":
        from hardware.hand.sim import SimHand

        if world is None:
            raise ValueError("a sim hand needs the cell's SimWorld")
        return SimHand(cfg, world)
    raise ValueError(f"unknown hand kind {cfg.kind!r}")
