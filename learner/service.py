"""The learner process: ingests episodes over Zenoh, stores them durably, trains dual-loop SAC, publishes
versioned parameters.

One thread does ingest, store, train and publish in turn, so the replay buffer and the networks are never
touched concurrently; Zenoh's own threads only queue queries and answer parameter look-ups.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, deque
from typing import Any

import zenoh

from learner.config import LearnerConfig
from learner.store import EpisodeStore
from learner.trainer import DualSAC, set_threads
from shared import keys
from shared.codec import WireError
from shared.messages import AckStatus, Episode, EpisodeAck, LearnerStatus, PolicyParams, decode, encode
from shared.policy import VARIANT
from shared.viz import Recorder
from shared.zenoh_session import open_session

log = logging.getLogger("ltdom.learner")


class Learner:
    """State of a running learner; ``run`` blocks until ``stop`` is set."""

    def __init__(self, cfg: LearnerConfig, stop: threading.Event | None = None) -> None:
        self.cfg = cfg
        self.stop = stop or threading.Event()
        self.store = EpisodeStore(cfg.data_dir / "episodes.sqlite")
        self.ckpt_dir = cfg.data_dir / "checkpoints"
        loaded = DualSAC.load(cfg.sac, self.ckpt_dir)
        if loaded is None:
            self.sac = DualSAC(cfg.sac)
            log.info("no checkpoint: starting from fresh networks")
        else:
            self.sac, meta = loaded
            log.info("resumed from checkpoint at %d updates", meta.get("updates", 0))
        self.rebuilt = self._rebuild_buffer()
        self.rejected: Counter[str] = Counter()
        self.duplicates = self.store.get_meta("duplicates_dropped")
        self.version = self.store.get_meta("param_version", -1)
        self.latest_params: bytes | None = None
        self.updates_at_publish = self.sac.updates
        self.since_checkpoint = 0
        self.train_debt = 0
        self.ingest_times: deque[float] = deque(maxlen=200)
        self.rec = Recorder("learner", cfg.recording_id, cfg.recording)

    def _rebuild_buffer(self) -> int:
        n = 0
        for stored in self.store.recent(self.cfg.sac.buffer_size):
            if stored.reward is not None:
                self.sac.add(stored.episode, stored.reward)
                n += 1
        if n:
            log.info("replay buffer rebuilt from the store: %d episodes", n)
        return n

    # --- parameters ---------------------------------------------------------------------------------------

    def publish(self, session: zenoh.Session) -> None:
        """Make a new version: record it durably first so versions only increase, then put it."""
        version = self.version + 1
        self.store.set_meta("param_version", version)
        params = PolicyParams.build(
            version,
            self.sac.actor_arrays(),
            variant=VARIANT,
            updates=self.sac.updates,
            created_at=time.time(),
        )
        blob = encode(params)
        self.version = version
        self.latest_params = blob
        self.updates_at_publish = self.sac.updates
        session.put(keys.PARAMS, blob)
        self.rec.set_time("updates", sequence=self.sac.updates)
        self.rec.scalar("learner/param_version", version)
        log.info("published parameters v%d after %d updates", version, self.sac.updates)

    def _serve_latest(self, query: zenoh.Query) -> None:
        blob = self.latest_params
        if blob is not None:
            query.reply(keys.PARAMS_LATEST, blob)

    # --- ingest -------------------------------------------------------------------------------------------

    def _reject(self, query: zenoh.Query, reason: str, detail: str, episode_id: str = "") -> None:
        self.rejected[reason] += 1
        log.warning("rejected episode on %s: %s: %s", query.key_expr, reason, detail)
        query.reply(
            query.key_expr, encode(EpisodeAck(episode_id, AckStatus.REJECTED, f"{reason}: {detail}"[:2000]))
        )
        query.drop()

    def ingest(self, queries: list[zenoh.Query]) -> int:
        """Validate, store in one transaction, then acknowledge; returns how many episodes were new."""
        valid: list[tuple[zenoh.Query, Episode, bytes]] = []
        for q in queries:
            payload = q.payload.to_bytes() if q.payload is not None else b""
            try:
                ep = decode(Episode, payload)
            except WireError as exc:
                self._reject(q, exc.reason, exc.detail)
                continue
            cell = keys.last_segment(str(q.key_expr))
            if ep.cell_id != cell:
                self._reject(
                    q, "cell_mismatch", f"episode of cell {ep.cell_id!r} on key of {cell!r}", ep.episode_id
                )
            elif self.cfg.known_cells is not None and ep.cell_id not in self.cfg.known_cells:
                self._reject(q, "unknown_cell", f"cell {ep.cell_id!r} is not configured", ep.episode_id)
            else:
                valid.append((q, ep, payload))
        if not valid:
            return 0
        fresh = self.store.insert_many([(ep, payload) for _, ep, payload in valid])
        new = 0
        for (q, ep, _), is_new in zip(valid, fresh, strict=True):
            q.reply(
                q.key_expr,
                encode(EpisodeAck(ep.episode_id, AckStatus.STORED if is_new else AckStatus.DUPLICATE)),
            )
            q.drop()
            if is_new:
                new += 1
                self.ingest_times.append(time.time())
                if ep.reward is not None:
                    self.sac.add(ep, ep.reward)
                self._log_episode(ep)
            else:
                self.duplicates += 1
        if new < len(valid):
            self.store.set_meta("duplicates_dropped", self.duplicates)
        return new

    def _log_episode(self, ep: Episode) -> None:
        if ep.reward is None:
            return
        self.rec.set_time("updates", sequence=self.sac.updates)
        self.rec.scalar(f"learner/reward/{ep.cell_id}", ep.reward)

    def ingest_rate(self) -> float:
        now = time.time()
        recent = [t for t in self.ingest_times if now - t <= 10.0]
        return len(recent) / 10.0

    def status(self) -> LearnerStatus:
        return LearnerStatus(
            version=max(self.version, 0),
            updates=self.sac.updates,
            buffer_size=self.sac.buffer_size,
            episodes_stored=self.store.count(),
            duplicates_dropped=self.duplicates,
            rejected=dict(self.rejected),
            ingest_per_s=self.ingest_rate(),
            paused=False,
            sent_at=time.time(),
        )

    def checkpoint(self) -> None:
        self.sac.save(self.ckpt_dir, {"param_version": self.version})
        self.since_checkpoint = 0

    # --- main loop ----------------------------------------------------------------------------------------

    def run(self) -> None:
        set_threads(self.cfg.torch_threads)
        with open_session(self.cfg.zenoh) as session:
            episodes_q = session.declare_queryable(keys.EPISODES_ALL)
            latest_q = session.declare_queryable(keys.PARAMS_LATEST, self._serve_latest)
            token = session.liveliness().declare_token(keys.alive("learner"))
            self.publish(session)
            next_beat = 0.0
            try:
                while not self.stop.is_set():
                    # acks never wait for training: ingest first, then at most one gradient step per loop
                    new = self.ingest(self._drain(episodes_q, block=self.train_debt == 0))
                    self.since_checkpoint += new
                    self.train_debt += self.cfg.sac.gradient_steps * new
                    if self.train_debt and self.sac.buffer_size >= max(self.cfg.sac.learning_starts, 1):
                        self._log_losses(self.sac.train(1))
                        self.train_debt -= 1
                        if self.sac.updates - self.updates_at_publish >= self.cfg.publish_every_updates:
                            self.publish(session)
                    elif self.train_debt:
                        self.train_debt = 0  # before learning_starts, gradient steps are not owed
                    if self.since_checkpoint >= self.cfg.checkpoint_every_episodes:
                        self.checkpoint()
                    now = time.time()
                    if now >= next_beat:
                        session.put(keys.LEARNER_STATUS, encode(self.status()))
                        next_beat = now + self.cfg.heartbeat_s
            finally:
                if self.since_checkpoint:
                    self.checkpoint()
                session.put(keys.LEARNER_STATUS, encode(self.status()))
                token.undeclare()
                latest_q.undeclare()
                episodes_q.undeclare()
        self.rec.flush()
        self.store.close()

    def _drain(self, q: zenoh.Queryable[Any], block: bool) -> list[zenoh.Query]:
        """Take the queries waiting now; when idle (``block``), wait up to 50 ms for the first one."""
        batch: list[zenoh.Query] = []
        deadline = time.time() + (0.05 if block else 0.0)
        while len(batch) < self.cfg.max_batch:
            item = q.try_recv()
            if item is None:
                if batch or time.time() >= deadline or self.stop.is_set():
                    break
                time.sleep(0.002)
                continue
            batch.append(item)
        return batch

    def _log_losses(self, losses: dict[str, float]) -> None:
        if not losses:
            return
        self.rec.set_time("updates", sequence=self.sac.updates)
        for name, value in losses.items():
            self.rec.scalar(f"learner/loss/{name}", value)


def main(cfg: LearnerConfig, stop: threading.Event | None = None) -> None:
    """Run the learner until ``stop`` is set (or SIGTERM/SIGINT, installed by the CLI)."""
    Learner(cfg, stop).run()
