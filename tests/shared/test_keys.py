"""Key expressions of wire protocol v1 and the id rule that keeps them safe."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import zenoh

from shared import keys

VALID = ["a", "0", "cell-a", "cell_01", "c" * 32, "9lives", "a-_-b"]
INVALID = [
    "",
    "A",
    "Cell",
    "cell/a",
    "cell*",
    "*",
    "**",
    "a$b",
    "a?b",
    "a#b",
    "-a",
    "_a",
    "a b",
    "c" * 33,
    "é",
    "cell\n",
    "cell\r\n",
    "\ncell",
    "cell.",
]


@pytest.mark.parametrize("value", VALID)
def test_valid_ids(value: str) -> None:
    assert keys.valid_id(value) is True
    assert keys.check_id(value) == value


@pytest.mark.parametrize("value", INVALID)
def test_invalid_ids(value: str) -> None:
    assert keys.valid_id(value) is False
    with pytest.raises(ValueError, match="must match"):
        keys.check_id(value)


def test_constants() -> None:
    assert keys.PREFIX == "ltdom/v1"
    assert keys.EPISODES_ALL == "ltdom/v1/episodes/*"
    assert keys.PARAMS == "ltdom/v1/params"
    assert keys.PARAMS_LATEST == "ltdom/v1/params/latest"
    assert keys.CELL_STATUS_ALL == "ltdom/v1/status/cells/*"
    assert keys.LEARNER_STATUS == "ltdom/v1/status/learner"
    assert keys.CONTROL_ALL == "ltdom/v1/control/all"
    assert keys.REWARD_ALL == "ltdom/v1/reward/*"
    assert keys.ALIVE_ALL == "ltdom/v1/alive/*"


@pytest.mark.parametrize(
    ("builder", "wildcard", "want"),
    [
        (keys.episodes, keys.EPISODES_ALL, "ltdom/v1/episodes/cell-a"),
        (keys.cell_status, keys.CELL_STATUS_ALL, "ltdom/v1/status/cells/cell-a"),
        (keys.control, None, "ltdom/v1/control/cell-a"),
        (keys.reward, keys.REWARD_ALL, "ltdom/v1/reward/cell-a"),
        (keys.alive, keys.ALIVE_ALL, "ltdom/v1/alive/cell-a"),
    ],
)
def test_builders(builder: Callable[[str], str], wildcard: str | None, want: str) -> None:
    key = builder("cell-a")
    assert key == want
    assert keys.last_segment(key) == "cell-a"
    ke = zenoh.KeyExpr(key)  # a canonical zenoh key expression
    assert str(ke) == key
    if wildcard is not None:
        assert zenoh.KeyExpr(wildcard).includes(ke)
    for bad in ("a/b", "*", "**", "A", "", "x$"):
        with pytest.raises(ValueError):
            builder(bad)


def test_wildcards_do_not_cross_families() -> None:
    assert not zenoh.KeyExpr(keys.EPISODES_ALL).includes(zenoh.KeyExpr(keys.reward("a")))
    assert not zenoh.KeyExpr(keys.CELL_STATUS_ALL).includes(zenoh.KeyExpr(keys.LEARNER_STATUS))
    assert not zenoh.KeyExpr(keys.EPISODES_ALL).includes(zenoh.KeyExpr(keys.PARAMS_LATEST))
    # params and params/latest are distinct keys: a subscriber on params does not see the queryable's key
    assert not zenoh.KeyExpr(keys.PARAMS).includes(zenoh.KeyExpr(keys.PARAMS_LATEST))


def test_every_key_constant_is_a_valid_key_expression() -> None:
    templates = [v for k, v in vars(keys).items() if k.isupper() and isinstance(v, str) and k != "PREFIX"]
    assert len(templates) == 13
    for template in templates:
        key = template.format(cell="c0", name="learner")
        assert key.startswith(keys.PREFIX + "/")
        zenoh.KeyExpr(key)


@pytest.mark.parametrize(
    ("key", "want"),
    [
        ("ltdom/v1/episodes/a", "a"),
        ("ltdom/v1/status/cells/cell_9", "cell_9"),
        ("ltdom/v1/params", "params"),
        ("single", "single"),
        ("trailing/", ""),
    ],
)
def test_last_segment(key: str, want: str) -> None:
    assert keys.last_segment(key) == want


def test_last_segment_of_a_zenoh_key_expr() -> None:
    assert keys.last_segment(zenoh.KeyExpr(keys.episodes("b7"))) == "b7"  # type: ignore[arg-type]
