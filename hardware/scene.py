"""What a cell knows about the object in front of it, independent of how that knowledge is obtained."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class SceneInfo:
    """The stack in the cell: identity, material, workspace tilt, current top layer (0-based) and size."""

    stack_id: str
    material: str
    tilt_deg: float
    layer_index: int
    stack_layers: int


@runtime_checkable
class SceneSource(Protocol):
    """Supplies SceneInfo; a simulated one also knows how many layers the hand really holds."""

    def scene(self) -> SceneInfo: ...

    def reported_layers(self) -> int | None: ...
