"""Recycler Protocol: the mechanism that puts turned layers back so training can continue unattended."""

from __future__ import annotations

from typing import Annotated, Literal, Protocol, runtime_checkable

from pydantic import Field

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


class ManualRecyclerConfig(StrictModel):
    """No mechanism: an operator restacks the layers; reset() asks for it and waits (hardware.recycler.manual)."""

    kind: Literal["manual"] = "manual"
    """Which driver: manual (log a request to restack, then wait)."""
    wait_s: float = Field(60.0, ge=0)
    """Seconds reset() waits for the operator after asking."""


AnyRecyclerConfig = Annotated[RecyclerConfig | ManualRecyclerConfig, Field(discriminator="kind")]
"""Recycler config as it appears in a cell config: the discriminator kind picks the model."""
