"""From a reading to a reward: every rule of reward/judge.py."""

from __future__ import annotations

from reward.judge import candidates, judge, window
from reward.registry import CellPosition, validate

STACK = validate({"stack_id": "b", "material": "book", "pages": {"first": 1, "last": 10}})


def at(p: int, uncertain: bool = False) -> CellPosition:
    return CellPosition("a", "b", p, uncertain, "ready", 0, 0)


def test_one_layer_is_reward_one_none_or_several_zero() -> None:
    assert (judge(STACK, at(3), 4).reward, judge(STACK, at(3), 4).layers) == (1.0, 1)
    assert (judge(STACK, at(3), 3).reward, judge(STACK, at(3), 3).layers) == (0.0, 0)
    v = judge(STACK, at(3), 6)
    assert (v.reward, v.layers, v.position, v.identity) == (0.0, 3, 6, "7")


def test_unknown_reading_gives_no_reward_and_an_uncertain_position() -> None:
    v = judge(STACK, at(3), None)
    assert v.reward is None and v.layers is None and v.position == 3 and v.uncertain
    lo, hi = window(STACK, at(3, uncertain=True), 2)
    assert (lo, hi) == (3, 7)  # the earlier episode's layers may have gone too
    assert [c.identity for c in candidates(STACK, lo, hi)] == ["4", "5", "6", "7", "8"]


def test_after_an_unknown_only_nothing_moved_is_certain() -> None:
    same = judge(STACK, at(3, uncertain=True), 3)
    assert same.reward == 0.0 and not same.uncertain
    on = judge(STACK, at(3, uncertain=True), 4)
    assert (
        on.reward is None and on.position == 4 and not on.uncertain
    )  # position re-established, reward unknown


def test_reset_when_the_last_layer_is_on_top_or_the_stack_is_exhausted() -> None:
    assert not judge(STACK, at(7), 8).reset
    assert judge(STACK, at(8), 9).reset  # the last layer (index 9) is on top: no next layer to read
    assert judge(STACK, at(2), 3, exhausted=True).reset
    short = validate({"stack_id": "b", "material": "book", "pages": {"first": 1, "last": 10}, "reset_at": 5})
    assert judge(short, at(4), 5).reset and not judge(short, at(3), 4).reset
    assert window(STACK, at(8), 4) == (8, 9)
