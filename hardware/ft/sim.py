"""Simulated wrist F/T sensor: contact wrench of the world plus noise, validated like a real reading."""

from __future__ import annotations

import numpy as np

from hardware.ft.base import ForceTorqueConfig, Wrench, checked_wrench
from hardware.sim.world import SimWorld

STALE_AGE_FACTOR = 10
"""An injected stale fault dates the sample this many maximum ages back (clearly stale)."""


class SimForceTorque:
    """Always fresh unless a fault is injected; NaN faults go through the same validation as real data."""

    def __init__(self, cfg: ForceTorqueConfig, world: SimWorld) -> None:
        self.cfg = cfg
        self.world = world

    def read(self) -> Wrench:
        self.world.advance(0.002)
        values, stamp = self.world.wrench(), self.world.t
        fault = self.world.ft_fault()
        if fault == "nan":
            values[2] = np.nan
        elif fault == "stale":
            stamp -= STALE_AGE_FACTOR * self.cfg.max_age_s
        return checked_wrench(values, stamp, self.world.t, self.cfg.max_age_s)

    def bias(self) -> None:
        self.world.zero_ft()

    def close(self) -> None:
        pass
