"""Fingertip tactile sensor Protocol and its frame (deformation field on a 25x25 grid, paper S4/S5)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from shared.config import StrictModel

FIELD_SHAPE = (25, 25, 3)
"""Grid rows run along alpha, columns along beta; channels are deformation along alpha, beta, gamma."""

Finger = Literal["index", "thumb"]


@dataclass(frozen=True)
class TactileFrame:
    """raw: the sensor's uint8 image; field: float32 (25, 25, 3) deformation in mm; timestamp in seconds."""

    raw: np.ndarray
    field: np.ndarray
    timestamp: float


class TactileConfig(StrictModel):
    """Fingertip tactile sensor driver selection."""

    kind: Literal["sim"] = "sim"
    """Which driver: sim (the compound-eye sensor driver is added later and imported lazily)."""
    max_age_s: float = 0.1
    """A frame older than this raises StaleData."""


@runtime_checkable
class Tactile(Protocol):
    """One fingertip's deformation field; read() raises StaleData when the sensor stalls."""

    finger: Finger

    def read(self) -> TactileFrame: ...

    def close(self) -> None: ...
