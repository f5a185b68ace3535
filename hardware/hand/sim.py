"""Simulated pneumatic hand: valve changes drive the world's slip and grasp physics."""

from __future__ import annotations

from hardware.hand.base import FingerSel, HandConfig, HandState
from hardware.sim.world import SimWorld


class SimHand:
    """Each call settles for cfg.settle_s of simulated time (the world's valve change accounts for it)."""

    def __init__(self, cfg: HandConfig, world: SimWorld) -> None:
        self.cfg = cfg
        self.world = world

    def _set(self, finger: FingerSel, value: bool) -> HandState:
        w = self.world
        index = value if finger in ("index", "both") else w.index_inflated
        thumb = value if finger in ("thumb", "both") else w.thumb_inflated
        w.set_fingers(index, thumb, self.cfg.settle_s)
        return self.state()

    def inflate(self, finger: FingerSel) -> HandState:
        return self._set(finger, True)

    def deflate(self, finger: FingerSel = "both") -> HandState:
        return self._set(finger, False)

    def state(self) -> HandState:
        return HandState(self.world.index_inflated, self.world.thumb_inflated)

    def close(self) -> None:
        self.deflate("both")
