"""Pick the Recycler implementation from its config; real drivers are imported only inside their branch."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hardware.recycler.base import Recycler, RecyclerConfig

if TYPE_CHECKING:
    from hardware.sim.world import SimWorld


def make_recycler(cfg: RecyclerConfig, world: SimWorld | None) -> Recycler:
    """Build the device; the sim needs the cell's shared SimWorld."""
    if cfg.kind == "sim":
        from hardware.recycler.sim import SimRecycler

        if world is None:
            raise ValueError("a sim recycler needs the cell's SimWorld")
        return SimRecycler(cfg, world)
    raise ValueError(f"unknown recycler kind {cfg.kind!r}")
