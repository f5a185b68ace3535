"""Streams spooled episodes to the learner as Zenoh queries and drops each from the spool only on its ack."""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from typing import Any

import zenoh

from actor.spool import Pending, Spool
from shared import keys
from shared.codec import WireError
from shared.messages import AckStatus, EpisodeAck, decode

log = logging.getLogger("ltdom.actor.sender")


class EpisodeSender:
    """Oldest first, one query per episode with up to ``window`` in flight, back-off while nobody answers."""

    def __init__(
        self,
        session: zenoh.Session,
        spool: Spool,
        cell_id: str,
        ack_timeout_s: float,
        drain_timeout_s: float,
        window: int = 8,
    ) -> None:
        self.session = session
        self.spool = spool
        self.key = keys.episodes(cell_id)
        self.ack_timeout_s = ack_timeout_s
        self.drain_timeout_s = drain_timeout_s
        self.wake = threading.Event()
        self.rejected: Counter[str] = Counter()
        self.acked = 0
        self.window = window

    def run(self, stop: threading.Event, producer_done: threading.Event) -> None:
        """Send until ``stop``; then keep draining for up to drain_timeout_s once the producer is done."""
        backoff = 0.1
        drain_deadline: float | None = None
        while True:
            if stop.is_set():
                drain_deadline = drain_deadline or time.time() + self.drain_timeout_s
                if time.time() > drain_deadline:
                    break
            batch = self.spool.pending(self.window)
            if not batch:
                if stop.is_set() and producer_done.is_set():
                    break
                self.wake.wait(0.2)
                self.wake.clear()
                continue
            progressed = False
            in_flight = [(item, self.start(item)) for item in batch]
            for item, replies in in_flight:
                self.spool.mark_attempt(item.episode_id)
                ack = self.finish(replies)
                if ack is None or ack.episode_id not in ("", item.episode_id):
                    if ack is not None:
                        log.error("ack for %s while sending %s: ignoring", ack.episode_id, item.episode_id)
                    continue
                if ack.status in (AckStatus.STORED, AckStatus.DUPLICATE):
                    self.spool.ack(item.episode_id)
                    self.acked += 1
                else:
                    log.error(
                        "learner rejected episode %s: %s (kept in dead_letter)", item.episode_id, ack.detail
                    )
                    self.spool.dead_letter(item.episode_id, ack.detail)
                progressed = True
            if progressed:
                backoff = 0.1
            else:
                stop.wait(backoff)
                backoff = min(backoff * 2, 5.0)

    def start(self, item: Pending) -> Any:
        """Send one episode's query now; its replies are collected by ``finish``."""
        try:
            return self.session.get(self.key, payload=item.payload, timeout=self.ack_timeout_s)
        except zenoh.ZError as exc:
            log.warning("sending episode failed: %s", exc)
            return None

    def finish(self, replies: Any) -> EpisodeAck | None:
        if replies is None:
            return None
        try:
            for reply in replies:
                if reply.ok is None:
                    continue
                try:
                    return decode(EpisodeAck, reply.ok.payload.to_bytes())
                except WireError as exc:
                    self.rejected[exc.reason] += 1
                    log.warning("bad ack: %s", exc)
        except zenoh.ZError as exc:
            log.warning("sending episode failed: %s", exc)
        return None
