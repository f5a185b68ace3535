"""Pneumatic hand on two solenoid valves wired to UR digital outputs (standard or tool, active high or low).

The outputs are set through ur_rtde's RTDEIOInterface, which the controller honours even in a protective
stop, so the fingers can always be deflated. Any failure while changing a valve, and any exception during
the settle wait (including KeyboardInterrupt), deflates both fingers before it propagates.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from hardware.arm.ur5 import RTDEIO
from hardware.errors import HardwareError
from hardware.hand.base import FingerSel, HandState, ValveHandConfig

log = logging.getLogger(__name__)


class ValveHand:
    """The Hand Protocol on UR digital outputs; the state is what was last written successfully."""

    def __init__(self, cfg: ValveHandConfig, io: RTDEIO, sleep: Callable[[float], None] = time.sleep) -> None:
        self.cfg = cfg
        self._io = io
        self._sleep = sleep
        self._write = io.setStandardDigitalOut if cfg.bank == "standard" else io.setToolDigitalOut
        self._state = HandState(False, False)
        self._apply(HandState(False, False), settle=False)

    def _level(self, inflated: bool) -> bool:
        return inflated if self.cfg.active_high else not inflated

    def _set_outputs(self, state: HandState) -> None:
        for output, inflated in (
            (self.cfg.index_output, state.index_inflated),
            (self.cfg.thumb_output, state.thumb_inflated),
        ):
            if not self._write(output, self._level(inflated)):
                raise HardwareError(f"valve hand: {self.cfg.bank} output {output} was not set")

    def _deflate_all(self) -> None:
        """Best effort: both valves to the deflated level, whatever failed before."""
        for output in (self.cfg.index_output, self.cfg.thumb_output):
            try:
                self._write(output, self._level(False))
            except Exception as exc:
                log.error("valve hand: cannot deflate output %d: %s", output, exc)
        self._state = HandState(False, False)

    def _apply(self, new: HandState, settle: bool = True) -> HandState:
        inflating = (new.index_inflated and not self._state.index_inflated) or (
            new.thumb_inflated and not self._state.thumb_inflated
        )
        try:
            self._set_outputs(new)
            self._state = new
            if settle:
                delay = self.cfg.settle_s if inflating else self.cfg.deflate_s
                self._sleep(self.cfg.settle_s if delay is None else delay)
        except BaseException as exc:
            self._deflate_all()
            if isinstance(exc, Exception) and not isinstance(exc, HardwareError):
                raise HardwareError(f"valve hand: {exc}") from exc
            raise
        return self._state

    def _target(self, finger: FingerSel, value: bool) -> HandState:
        s = self._state
        return HandState(
            value if finger in ("index", "both") else s.index_inflated,
            value if finger in ("thumb", "both") else s.thumb_inflated,
        )

    def inflate(self, finger: FingerSel) -> HandState:
        return self._apply(self._target(finger, True))

    def deflate(self, finger: FingerSel = "both") -> HandState:
        return self._apply(self._target(finger, False))

    def state(self) -> HandState:
        return self._state

    def close(self) -> None:
        self._deflate_all()
