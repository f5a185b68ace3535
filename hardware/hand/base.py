"""Pneumatic two-finger hand Protocol: each finger is either inflated (bent, pressing) or deflated."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

from shared.config import StrictModel

FingerSel = Literal["index", "thumb", "both"]


@dataclass(frozen=True)
class HandState:
    """Valve state of each finger."""

    index_inflated: bool
    thumb_inflated: bool


class HandConfig(StrictModel):
    """Pneumatic valve driver selection."""

    kind: Literal["sim"] = "sim"
    """Which driver: sim (the valve board driver is added later and imported lazily)."""
    settle_s: float = 1.0
    """Time for a finger to inflate or relax before sensors are read (paper: 1 s)."""


@runtime_checkable
class Hand(Protocol):
    """Inflate/deflate fingers; each call returns the resulting state once the fingers have settled."""

    def inflate(self, finger: FingerSel) -> HandState: ...

    def deflate(self, finger: FingerSel = "both") -> HandState: ...

    def state(self) -> HandState: ...

    def close(self) -> None: ...
