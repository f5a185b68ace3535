"""Recycler Protocol: the mechanism that puts turned layers back so training can continue unattended."""

from __future__ import annotations

from typing import Literal, Protocol, runtime_checkable

from shared.config import StrictModel


class RecyclerConfig(StrictModel):
    """Recycling mechanism driver selection."""

    kind: Literal["sim"] = "sim"
    """Which driver: sim (the real mechanism's driver is added later and imported lazily)."""


@runtime_checkable
class Recycler(Protocol):
    """reset() restores the stack to its first layer."""

    def reset(self) -> None: ...

    def close(self) -> None: ...
