"""The reward/reset service: answers each cell's post-grasp question (how many layers, so what reward) and
says when the stack must be reset.

For now it trusts the layer count a simulated cell reports; reading page numbers and QR codes from the image
plugs in here later.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter

import zenoh

from reward.config import RewardConfig
from reward.registry import Registry
from shared import keys
from shared.codec import WireError
from shared.messages import RewardReply, RewardRequest, decode, encode
from shared.zenoh_session import open_session

log = logging.getLogger("ltdom.reward")


def judge(req: RewardRequest, trust_reported: bool) -> tuple[float | None, int | None, str]:
    """Reward 1 for exactly one layer, 0 for none or several, None when the count is unknown."""
    if trust_reported and req.reported_layers is not None:
        n = req.reported_layers
        return (1.0 if n == 1 else 0.0), n, "reported by the simulated cell"
    return None, None, "no reader could tell the layer count"


class RewardService:
    def __init__(self, cfg: RewardConfig, stop: threading.Event | None = None) -> None:
        self.cfg = cfg
        self.stop = stop or threading.Event()
        self.registry = Registry(cfg.db_path)
        self.rejected: Counter[str] = Counter()
        self.answered = 0

    def handle(self, query: zenoh.Query) -> None:
        try:
            self._handle(query)
        except Exception:  # a Zenoh callback must never take the service down
            self.rejected["internal_error"] += 1
            log.exception("reward request failed")

    def _handle(self, query: zenoh.Query) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            req = decode(RewardRequest, payload)
            if req.cell_id != keys.last_segment(str(query.key_expr)):
                raise WireError("cell_mismatch", f"request of cell {req.cell_id!r} on another cell's key")
        except WireError as exc:
            self.rejected[exc.reason] += 1
            log.warning("rejected reward request: %s", exc)
            query.reply_err(str(exc).encode())
            query.drop()
            return
        reward, layers, detail = judge(req, self.cfg.trust_reported_layers)
        nxt = self.registry.record(
            req.episode_id, req.cell_id, req.stack_id, req.layer_index, req.stack_layers, reward, layers
        )
        reply = RewardReply(
            episode_id=req.episode_id,
            reward=reward,
            layers_lifted=layers,
            identity=None if layers is None else f"{req.stack_id}#{req.layer_index}",
            reset=nxt >= req.stack_layers,
            detail=detail,
        )
        query.reply(query.key_expr, encode(reply))
        query.drop()
        self.answered += 1

    def run(self) -> None:
        with open_session(self.cfg.zenoh) as session:
            q = session.declare_queryable(keys.REWARD_ALL, self.handle)
            token = session.liveliness().declare_token(keys.alive("reward"))
            self.stop.wait()
            token.undeclare()
            q.undeclare()
        self.registry.close()


def main(cfg: RewardConfig, stop: threading.Event | None = None) -> None:
    """Serve rewards until ``stop`` is set."""
    RewardService(cfg, stop).run()
