"""Simulated fingertip tactile sensor reading the world's deformation field."""

from __future__ import annotations

import numpy as np

from hardware.sim.world import SimWorld
from hardware.tactile.base import Finger, TactileConfig, TactileFrame, condition

RAW_ZERO_LEVEL = 128.0
"""Grey level of an undeformed cell in the stand-in raw image (the middle of uint8)."""


class SimTactile:
    """The raw image is the field mapped to uint8 (128 = no deformation), standing in for the sensor image."""

    def __init__(self, cfg: TactileConfig, world: SimWorld, finger: Finger) -> None:
        self.cfg = cfg
        self.world = world
        self.finger: Finger = finger

    def read(self) -> TactileFrame:
        self.world.check_tactile()
        self.world.advance(1 / 60)
        field = self.world.tactile(self.finger)
        raw = np.clip(RAW_ZERO_LEVEL + field * 200.0, 0, 255).astype(np.uint8)
        return TactileFrame(raw, condition(field, self.cfg), self.world.t)

    def close(self) -> None:
        pass
