"""Hardware failures, typed so that the actor can tell a retryable glitch from a broken device."""

from __future__ import annotations


class HardwareError(RuntimeError):
    """Any device failure; the cell's safety path catches this and leaves the hand deflated."""


class SensorTimeout(HardwareError):
    """A device gave no data within its timeout (camera frame, serial reply)."""


class StaleData(HardwareError):
    """The newest reading is older than the device's freshness limit, so it no longer describes the robot."""


class InvalidReading(HardwareError):
    """A reading arrived but is unusable (NaN, wrong shape), so it must not reach the policy."""


class SafetyStop(HardwareError):
    """The arm stopped for safety (robot protective/emergency stop, force or workspace limit).

    reason names which limit or stop fired (e.g. "protective_stop", "force_limit"), so the actor can mark
    the episode; detail says what was measured. Whoever raises it has already stopped the arm and deflated
    the hand, or is about to.
    """

    def __init__(self, reason: str, detail: str = "") -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"safety stop ({reason}){': ' + detail if detail else ''}")
