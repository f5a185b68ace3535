"""From a reading to a reward, pure functions: which identities are plausible now, how many layers moved, and
whether the stack must be reset. No I/O, so every rule is tested directly.

Layers only ever leave the top of a stack (a reset puts them all back), so after a grasp from the layer at
``position`` the top shows ``position + moved``. Reward 1 is exactly one layer; 0 is none or several; an
unknown reading gives no reward and leaves the position uncertain: the next reading re-establishes it (and is
itself unknown unless nothing moved at all, since the earlier episode's share cannot be told apart).
"""

from __future__ import annotations

from dataclasses import dataclass

from reward.readers import Candidate
from reward.registry import CellPosition, StackRecord


@dataclass(frozen=True)
class Verdict:
    """The answer for one episode and the cell's position afterwards."""

    reward: float | None
    layers: int | None
    identity: str | None
    position: int
    uncertain: bool
    reset: bool
    detail: str


def window(stack: StackRecord, pos: CellPosition, ahead: int) -> tuple[int, int]:
    """Inclusive range of top-layer indices a post-grasp frame can plausibly show."""
    lo = pos.position
    hi = lo + ahead + (ahead if pos.uncertain else 0)
    return lo, min(hi, len(stack.layers) - 1)


def candidates(stack: StackRecord, lo: int, hi: int) -> list[Candidate]:
    return [Candidate(stack.layers[i].identity, stack.layers[i].kind) for i in range(lo, hi + 1)]


def judge(stack: StackRecord, pos: CellPosition, read_index: int | None, exhausted: bool = False) -> Verdict:
    """Reward, layers moved and the new position, given the index of the identity read (None: unknown)."""
    p = pos.position
    if read_index is None:
        reset = exhausted or p >= stack.reset_position
        return Verdict(None, None, None, p, True, reset, "identity not read confidently: reward unknown")
    ident = stack.layers[read_index].identity
    if read_index < p:
        raise ValueError(f"read index {read_index} is behind the position {p}: not a plausible identity")
    reset = exhausted or read_index >= stack.reset_position
    if pos.uncertain and read_index != p:
        return Verdict(
            None,
            None,
            ident,
            read_index,
            False,
            reset,
            f"position re-established at layer {read_index} after an unknown reading: this episode's count is unknown",
        )
    moved = read_index - p
    reward = 1.0 if moved == 1 else 0.0
    what = {0: "no layer moved", 1: "exactly one layer moved"}.get(moved, f"{moved} layers moved")
    return Verdict(reward, moved, ident, read_index, False, reset, what)
