"""Simulated recycler: puts every layer back."""

from __future__ import annotations

from hardware.recycler.base import RecyclerConfig
from hardware.sim.world import SimWorld


class SimRecycler:
    """Restores the world's stack to its first layer."""

    def __init__(self, cfg: RecyclerConfig, world: SimWorld) -> None:
        self.cfg = cfg
        self.world = world

    def reset(self) -> None:
        self.world.reset_stack()

    def close(self) -> None:
        pass
