"""The reward service over real Zenoh on loopback: rewards from the page read, idempotent retries, reset at
the last layer and the first-layer check, reset actions, and malformed queries answered with an error."""

from __future__ import annotations

import http.server
import json
import sys
import threading
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import ClassVar

import cv2
import msgpack
import numpy as np
import pytest

from reward.config import ResetAction, RewardConfig
from reward.readers import IdentityReader
from reward.registry import Registry, validate
from reward.service import RequestError, RewardService
from shared import keys
from shared.config import ZenohConfig
from shared.messages import RewardReply, RewardRequest, decode, encode
from shared.zenoh_session import open_session
from tests.conftest import free_endpoint

REGION = (0.6, 0.7, 1.0, 1.0)


def page_image(number: str, seed: int = 0) -> np.ndarray:
    """A clean page: body text with numbers in it, the page number in the lower right margin."""
    rng = np.random.default_rng(seed)
    img = np.full((480, 640, 3), (222, 236, 244), np.uint8)
    for y in range(40, 300, 22):
        words = " ".join(
            str(rng.choice(["layer", "page", "grasp", "12", "7", "stack", "the"])) for _ in range(8)
        )
        cv2.putText(img, words, (30, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (40, 40, 40), 1, cv2.LINE_AA)
    cv2.putText(img, number, (540, 430), cv2.FONT_HERSHEY_DUPLEX, 1.0, (30, 30, 30), 2, cv2.LINE_AA)
    return img


def request(
    image: np.ndarray | None,
    *,
    cell: str = "a",
    stack: str = "book-6",
    reported: int | None = None,
    purpose: str | None = None,
    episode: str | None = None,
) -> RewardRequest:
    return RewardRequest(cell, episode or str(uuid.uuid4()), stack, "book", 0, 6, reported, image, purpose)


def make_service(tmp: Path, reader: IdentityReader, **kw: object) -> RewardService:
    with Registry(tmp / "reg.sqlite") as reg:
        reg.register(
            validate(
                {
                    "stack_id": "book-6",
                    "material": "book",
                    "pages": {"first": 1, "last": 6},
                    "page_region": list(REGION),
                }
            )
        )
    cfg = RewardConfig(db_path=tmp / "reg.sqlite", **kw)  # type: ignore[arg-type]
    return RewardService(cfg, reader=reader)


def test_rewards_follow_the_pages_and_the_stack_resets_at_its_end(
    tmp_path: Path, reader: IdentityReader
) -> None:
    svc = make_service(tmp_path, reader)
    first = svc.answer(request(page_image("2"), reported=1))
    assert (first.reward, first.layers_lifted, first.identity, first.reset) == (1.0, 1, "2", False)
    assert first.confidence is not None and first.confidence >= 0.97
    again = svc.answer(request(page_image("3"), episode=first.episode_id))  # a retried query: same answer
    assert again == first
    none = svc.answer(request(page_image("2", seed=1), reported=0))
    assert (none.reward, none.layers_lifted) == (0.0, 0)
    several = svc.answer(request(page_image("5"), reported=2))  # 3 read, the sim says 2: counted
    assert (several.reward, several.layers_lifted, several.reset) == (0.0, 3, False)
    last = svc.answer(request(page_image("6")))
    assert (last.reward, last.reset) == (1.0, True)  # the last layer is on top: reset
    nope = svc.answer(request(page_image("3"), purpose="reset_check"))
    assert nope.reset and "not read" in nope.detail
    ok = svc.answer(request(page_image("1"), purpose="reset_check"))
    assert not ok.reset and ok.identity == "1"
    after = svc.answer(request(page_image("2", seed=2), reported=1))
    assert (after.reward, after.layers_lifted) == (1.0, 1)
    m = svc.registry.metrics()
    assert m["reward/disagreements"] == 1 and m["reward/resets"] == 1 and m["reward/resets_sent"] == 1
    pos = svc.registry.cell("a")
    assert pos is not None and (pos.position, pos.resets, pos.state) == (1, 1, "ready")
    svc.registry.close()


def test_unknown_reading_then_the_position_is_found_again(tmp_path: Path, reader: IdentityReader) -> None:
    svc = make_service(tmp_path, reader)
    blank = svc.answer(request(np.full((480, 640, 3), 230, np.uint8), reported=1))
    assert blank.reward is None and blank.layers_lifted is None and blank.confidence is None
    found = svc.answer(request(page_image("3")))  # 1 -> ? -> 3: this episode's share is unknown
    assert found.reward is None and found.identity == "3"
    pos = svc.registry.cell("a")
    assert pos is not None and pos.position == 2 and not pos.uncertain
    assert svc.answer(request(page_image("4"))).reward == 1.0
    svc.registry.close()


def test_exhausted_stack_is_reset(tmp_path: Path, reader: IdentityReader) -> None:
    svc = make_service(tmp_path, reader)
    svc.registry.set_exhausted("book-6")
    assert svc.answer(request(page_image("2"))).reset
    svc.registry.close()


def test_requests_that_cannot_be_answered(tmp_path: Path, reader: IdentityReader) -> None:
    svc = make_service(tmp_path, reader)
    with pytest.raises(RequestError, match="unknown_stack"):
        svc.answer(request(page_image("2"), stack="nobody", reported=None))
    sim = svc.answer(request(page_image("2"), stack="nobody", reported=1))  # an unregistered sim stack
    assert sim.reward == 1.0 and "reported" in sim.detail
    with pytest.raises(RequestError, match="no_image"):
        svc.answer(request(None))
    with pytest.raises(RequestError, match="bad_image"):
        svc.answer(request(np.zeros((20, 640, 3), np.uint8)))
    svc.registry.close()


class _Hook(http.server.BaseHTTPRequestHandler):
    calls: ClassVar[list[dict[str, str]]] = []

    def do_POST(self) -> None:
        body = self.rfile.read(int(self.headers["Content-Length"]))
        _Hook.calls.append(json.loads(body))
        self.send_response(204)
        self.end_headers()

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture
def hook() -> Iterator[str]:
    srv = http.server.HTTPServer(("127.0.0.1", 0), _Hook)
    t = threading.Thread(target=srv.serve_forever, daemon=True)
    t.start()
    yield f"http://127.0.0.1:{srv.server_address[1]}/recycle"
    srv.shutdown()


@pytest.mark.parametrize("kind", ["http", "digital_output", "command", "operator"])
def test_reset_actions_run_before_the_first_layer_is_checked(
    kind: str, tmp_path: Path, reader: IdentityReader, hook: str
) -> None:
    gpio, marker = tmp_path / "gpio", tmp_path / "marker"
    action = {
        "http": {"kind": "http", "url": hook},
        "digital_output": {"kind": "digital_output", "path": str(gpio), "pulse_s": 0.05},
        "command": {
            "kind": "command",
            "argv": [
                sys.executable,
                "-c",
                f"import sys; open({str(marker)!r}, 'w').write(' '.join(sys.argv[1:]))",
            ],
        },
        "operator": {"kind": "operator"},
    }[kind]
    _Hook.calls.clear()
    svc = make_service(tmp_path, reader, reset_actions={"a": ResetAction.model_validate(action)})
    svc.registry.put_cell(svc.registry.cell("a") or _pos(4))
    assert svc.answer(request(page_image("6"))).reset
    for _ in range(100):  # the action runs in its own thread; a check while it runs says so
        rep = svc.answer(request(page_image("1"), purpose="reset_check"))
        if "still running" not in rep.detail:
            break
        threading.Event().wait(0.05)
    assert not rep.reset and rep.identity == "1", rep.detail
    if kind == "http":
        assert _Hook.calls == [{"cell_id": "a", "stack_id": "book-6"}]
    elif kind == "digital_output":
        assert gpio.read_text() == "0\n"
    elif kind == "command":
        assert marker.read_text() == "a book-6"
    svc.registry.close()


def _pos(p: int):  # type: ignore[no-untyped-def]
    from reward.registry import CellPosition

    return CellPosition("a", "book-6", p, False, "ready", 0, 0)


def test_failed_reset_action_is_retried_and_reported(tmp_path: Path, reader: IdentityReader) -> None:
    bad = ResetAction(kind="command", argv=[sys.executable, "-c", "raise SystemExit(3)"])
    svc = make_service(tmp_path, reader, reset_actions={"a": bad}, reset_confirm_attempts=2)
    svc.registry.put_cell(_pos(4))
    assert svc.answer(request(page_image("6"))).reset
    for _ in range(100):
        rep = svc.answer(request(page_image("1"), purpose="reset_check"))
        if "still running" not in rep.detail:
            break
        threading.Event().wait(0.05)
    assert rep.reset and "exited 3" in rep.detail
    assert [e["kind"] for e in svc.registry.events("reset_action_failed")] == ["reset_action_failed"]
    svc.registry.close()


def test_over_zenoh_malformed_queries_get_errors_and_the_service_stays_up(
    tmp_path: Path, reader: IdentityReader
) -> None:
    ep = free_endpoint()
    with Registry(tmp_path / "reg.sqlite") as reg:
        reg.register(
            validate(
                {
                    "stack_id": "book-6",
                    "material": "book",
                    "pages": {"first": 1, "last": 6},
                    "page_region": list(REGION),
                }
            )
        )
    stop = threading.Event()
    svc = RewardService(
        RewardConfig(zenoh=ZenohConfig(listen=[ep]), db_path=tmp_path / "reg.sqlite"), stop, reader
    )
    t = threading.Thread(target=svc.run, daemon=True)
    t.start()
    img_bad = {"dtype": "uint8", "shape": [480, 640, 3], "data": b"\0" * 100}
    corrupt = msgpack.packb(
        {**request(None).body(), "type": "reward_request", "schema": [1, 0], "image": img_bad}
    )
    four = {"dtype": "uint8", "shape": [64, 64, 4], "data": b"\0" * (64 * 64 * 4)}
    channels = msgpack.packb(
        {**request(None).body(), "type": "reward_request", "schema": [1, 0], "image": four}
    )
    cases = {
        "garbage": (keys.reward("a"), b"\x93\x00garbage"),
        "wrong cell": (keys.reward("b"), encode(request(page_image("2")))),
        "corrupt image": (keys.reward("a"), corrupt),
        "four channels": (keys.reward("a"), channels),
        "tiny image": (keys.reward("a"), encode(request(np.zeros((8, 8, 3), np.uint8)))),
        "real cell, unknown stack": (keys.reward("a"), encode(request(page_image("2"), stack="zz"))),
    }
    try:
        with open_session(ZenohConfig(connect=[ep])) as s:
            for _ in range(100):  # the first query also waits until the queryable is routed to
                replies = list(s.get(keys.reward("a"), payload=cases["garbage"][1], timeout=1.0))
                if replies:
                    break
                stop.wait(0.1)
            for name, (key, payload) in cases.items():
                if name != "garbage":
                    replies = list(s.get(key, payload=payload, timeout=10.0))
                assert len(replies) == 1 and replies[0].err is not None, name
                assert b":" in replies[0].err.payload.to_bytes(), name  # "reason: detail"
            ok = list(s.get(keys.reward("a"), payload=encode(request(page_image("2"))), timeout=10.0))
            assert ok[0].ok is not None
            rep = decode(RewardReply, ok[0].ok.payload.to_bytes())
            assert (rep.reward, rep.identity) == (1.0, "2")
        assert sum(svc.rejected.values()) == len(cases)
        assert {"cell_mismatch", "bad_image", "unknown_stack"} <= set(svc.rejected)
    finally:
        stop.set()
        t.join(timeout=10)
