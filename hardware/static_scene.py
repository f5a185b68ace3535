"""What a real cell knows about its stack: what the operator put there (from config), never the layer count."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from hardware.scene import SceneInfo
from shared.config import StrictModel


class SceneConfig(StrictModel):
    """The stack an operator placed in a real cell."""

    stack_id: str = "stack-1"
    """Name of the stack (book, fabric pile), recorded in every episode."""
    material: str = "printer_paper"
    """Material label recorded in every episode."""
    tilt_deg: float = Field(0.0, ge=0.0, le=90.0)
    """Measured workspace inclination."""
    stack_layers: int = Field(50, ge=1)
    """Layers in the stack when it is (re)stacked."""
    identity_kind: Literal["page", "qr"] = "page"
    """How the layers show who they are: printed page numbers or QR codes."""
    identities: list[str] | None = None
    """Registered identities from the top of the full stack; none: '1'..'N' for pages, '<stack_id>:0000'.. for QR."""

    @model_validator(mode="after")
    def _count(self) -> SceneConfig:
        if self.identities is not None and len(self.identities) != self.stack_layers:
            raise ValueError(f"identities has {len(self.identities)} entries for {self.stack_layers} layers")
        return self


class StaticScene:
    """SceneSource of a real cell: layer_index counts recycler resets only; reported_layers is unknown."""

    def __init__(self, cfg: SceneConfig) -> None:
        self.cfg = cfg
        self.layer_index = 0

    def scene(self) -> SceneInfo:
        c = self.cfg
        return SceneInfo(
            c.stack_id, c.material, c.tilt_deg, self.layer_index, c.stack_layers, c.identity_kind
        )

    def reported_layers(self) -> int | None:
        return None

    def layer_sequence(self) -> list[str]:
        c = self.cfg
        if c.identities is not None:
            return list(c.identities)
        if c.identity_kind == "page":
            return [str(i + 1) for i in range(c.stack_layers)]
        return [f"{c.stack_id}:{i:04d}" for i in range(c.stack_layers)]

    def restacked(self) -> None:
        self.layer_index = 0
