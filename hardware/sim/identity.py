"""Identities the layers carry visibly, shared with the reward service: page numbers and QR payloads.

A page shows its number, ``str(index + 1)``; a fabric, towel, T-shirt, bag or pancake layer shows a QR code
whose payload is ``f"{stack_id}:{index:04d}"``. ``index`` is the 0-based position of the layer in the full
stack (0 = the top of a freshly reset stack), so in a hybrid stack paper layer 1 prints "2" and fabric layer
2 carries "<stack_id>:0002". A lab registers the sequence of a stack as ``layer_sequence()`` returns it.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hardware.sim.materials import IdentityKind

MAX_IDENTITY_CHARS = 64
IDENTITY_CACHE_SIZE = 512
"""QR symbols kept rendered (one per layer of the stacks in use)."""
QR_QUIET_ZONE_MODULES = 4
"""The blank margin around a QR symbol, in modules."""


def layer_identity(stack_id: str, kind: IdentityKind, index: int) -> str:
    """The identity printed on layer ``index`` of stack ``stack_id``: a page number or a QR payload."""
    if index < 0:
        raise ValueError(f"layer index must be >= 0, got {index}")
    if kind == "page":
        return str(index + 1)
    if kind == "qr":
        ident = f"{stack_id}:{index:04d}"
        if len(ident) > MAX_IDENTITY_CHARS:
            raise ValueError(f"QR identity longer than {MAX_IDENTITY_CHARS} characters: {ident!r}")
        return ident
    raise ValueError(f"unknown identity kind {kind!r}")


@lru_cache(maxsize=IDENTITY_CACHE_SIZE)
def qr_modules(payload: str) -> np.ndarray:
    """The QR symbol's dark modules as a bool matrix, with the 4-module quiet zone (error level M)."""
    import segno

    code = segno.make_qr(payload, error="m", boost_error=False)
    rows = [list(r) for r in code.matrix_iter(scale=1, border=QR_QUIET_ZONE_MODULES)]
    return np.array(rows, dtype=bool)


__all__ = ["MAX_IDENTITY_CHARS", "layer_identity", "qr_modules"]
