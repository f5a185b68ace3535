"""Force/torque sensor Protocol and the Wrench it returns (fingertip frame H)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from hardware.errors import InvalidReading, StaleData
from shared.config import StrictModel


@dataclass(frozen=True)
class Wrench:
    """values = (f_alpha, f_beta, f_gamma [N], m_alpha, m_beta, m_gamma [Nm]) in H; timestamp in seconds."""

    values: np.ndarray
    timestamp: float

    @property
    def force(self) -> np.ndarray:
        return self.values[:3]

    @property
    def torque(self) -> np.ndarray:
        return self.values[3:]


def checked_wrench(values: np.ndarray, timestamp: float, now: float, max_age_s: float) -> Wrench:
    """Validate a raw reading so that every driver rejects NaN and old data the same way."""
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (6,) or not np.isfinite(v).all():
        raise InvalidReading(f"F/T reading not 6 finite values: {v!r}")
    if now - timestamp > max_age_s:
        raise StaleData(f"F/T reading is {now - timestamp:.3f} s old (limit {max_age_s} s)")
    return Wrench(v, timestamp)


class ForceTorqueConfig(StrictModel):
    """Wrist F/T sensor driver selection."""

    kind: Literal["sim"] = "sim"
    """Which driver: sim (a serial/ethernet driver is added later and imported lazily)."""
    max_age_s: float = 0.05
    """A reading older than this raises StaleData."""


@runtime_checkable
class ForceTorque(Protocol):
    """Wrist wrench in H; read() raises StaleData (no fresh sample) or InvalidReading (NaN)."""

    def read(self) -> Wrench: ...

    def bias(self) -> None: ...

    def close(self) -> None: ...
