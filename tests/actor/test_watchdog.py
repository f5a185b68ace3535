"""The stale-policy watchdog: a cell pauses when the learner goes silent and says why; it resumes when the
learner is heard again. Real Zenoh, a real simulated cell, parameters published by hand."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from actor.config import ActorConfig
from actor.service import Actor
from learner.trainer import DualSAC
from shared import keys
from shared.config import SACConfig, ZenohConfig
from shared.messages import CellState, CellStatus, LearnerStatus, PolicyParams, decode, encode
from shared.policy import VARIANT
from shared.zenoh_session import open_session
from tests.conftest import free_endpoint
from tests.learner.test_http import configure_fast_slip, wait_for


def test_cell_pauses_on_a_silent_learner_and_resumes(tmp_path: Path) -> None:
    configure_fast_slip(tmp_path)
    ep = free_endpoint()
    statuses: list[CellStatus] = []
    with open_session(ZenohConfig(listen=[ep])) as learner_side:
        learner_side.declare_subscriber(
            keys.CELL_STATUS_ALL, lambda s: statuses.append(decode(CellStatus, s.payload.to_bytes()))
        )
        sac = SACConfig()
        blob = encode(
            PolicyParams.build(
                0, DualSAC(sac).actor_arrays(), variant=VARIANT, updates=0, created_at=time.time()
            )
        )
        learner_side.declare_queryable(
            keys.PARAMS_LATEST, lambda q: (q.reply(keys.PARAMS_LATEST, blob), q.drop())
        )
        cfg = ActorConfig(
            cell_id="a",
            zenoh=ZenohConfig(connect=[ep]),
            spool_path=tmp_path / "spool.sqlite",
            learner_silence_s=1.5,
            ack_timeout_s=0.5,
            drain_timeout_s=0.0,
            reward_timeout_s=0.2,
            heartbeat_s=0.2,
        )
        stop = threading.Event()
        actor = Actor(cfg, stop)
        t = threading.Thread(target=actor.run, daemon=True)
        t.start()
        try:
            paused = wait_for(
                lambda: next(
                    (
                        s
                        for s in reversed(statuses)
                        if s.state is CellState.PAUSED and (s.last_error or "").startswith("stale")
                    ),
                    None,
                ),
                60,
                "the watchdog to pause the cell",
            )
            assert "learner silent" in (paused.last_error or "")
            done = paused.episodes_done
            time.sleep(1.0)
            assert statuses[-1].episodes_done == done, "a paused cell runs no episodes"

            def beat() -> None:
                st = LearnerStatus(0, 0, 0, 0, 0, {}, 0.0, False, time.time())
                learner_side.put(keys.LEARNER_STATUS, encode(st))

            def running_again() -> bool:
                beat()
                return statuses[-1].state is CellState.RUNNING or statuses[-1].episodes_done > done

            wait_for(running_again, 30, "the cell to resume once the learner is heard")
        finally:
            stop.set()
            t.join(timeout=30)
