"""What a cell knows about the object in front of it, independent of how that knowledge is obtained."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable


@dataclass(frozen=True)
class SceneInfo:
    """The stack in the cell: identity, material, workspace tilt, current top layer (0-based) and size.

    identity_kind says how the current top layer shows its identity: a printed page number ("page") or a
    QR code ("qr"); in hybrid stacks it alternates with the layers (hardware.sim.identity).
    """

    stack_id: str
    material: str
    tilt_deg: float
    layer_index: int
    stack_layers: int
    identity_kind: Literal["page", "qr"] = "page"


@runtime_checkable
class SceneSource(Protocol):
    """Supplies SceneInfo and the stack's registered identities; a simulated one also knows the held count."""

    def scene(self) -> SceneInfo: ...

    def reported_layers(self) -> int | None: ...

    def layer_sequence(self) -> list[str]:
        """Expected identities of the stack's layers from the top of the full stack (what a lab registers)."""
        ...
