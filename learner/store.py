"""The learner's durable episode store: SQLite in WAL mode with full fsync; an episode is acknowledged only
after the transaction that holds it has committed."""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from shared.messages import Episode, decode

SCHEMA = """
CREATE TABLE IF NOT EXISTS episodes (
    rowid_ INTEGER PRIMARY KEY AUTOINCREMENT,
    episode_id TEXT NOT NULL UNIQUE,
    cell_id TEXT NOT NULL,
    seq INTEGER NOT NULL,
    policy_version INTEGER NOT NULL,
    material TEXT NOT NULL,
    selection INTEGER NOT NULL,
    reward REAL,
    layers_lifted INTEGER,
    label_source TEXT NOT NULL DEFAULT 'service',
    finished_at REAL NOT NULL,
    received_at REAL NOT NULL,
    payload BLOB NOT NULL
);
CREATE INDEX IF NOT EXISTS episodes_cell ON episodes(cell_id, seq);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value INTEGER NOT NULL);
"""


@dataclass(frozen=True)
class StoredEpisode:
    episode: Episode
    reward: float | None


class EpisodeStore:
    """Append-only episode storage with duplicate detection by episode_id."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.executescript(SCHEMA)

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> EpisodeStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def insert_many(self, items: Sequence[tuple[Episode, bytes]]) -> list[bool]:
        """Store episodes in one transaction; returns, per item, whether it was new (False: a duplicate)."""
        now = time.time()
        fresh: list[bool] = []
        cur = self._db.cursor()
        cur.execute("BEGIN IMMEDIATE")
        try:
            for ep, payload in items:
                cur.execute(
                    "INSERT OR IGNORE INTO episodes (episode_id, cell_id, seq, policy_version, material, selection,"
                    " reward, layers_lifted, finished_at, received_at, payload)"
                    " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        ep.episode_id,
                        ep.cell_id,
                        ep.seq,
                        ep.policy_version,
                        ep.scene.material,
                        ep.selection,
                        ep.reward,
                        ep.layers_lifted,
                        ep.finished_at,
                        now,
                        payload,
                    ),
                )
                fresh.append(cur.rowcount == 1)
            cur.execute("COMMIT")
        except BaseException:
            cur.execute("ROLLBACK")
            raise
        return fresh

    def count(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    def recent(self, limit: int) -> Iterator[StoredEpisode]:
        """The newest ``limit`` episodes in arrival order, for rebuilding the replay buffer."""
        rows = self._db.execute(
            "SELECT payload, reward FROM (SELECT rowid_, payload, reward FROM episodes ORDER BY rowid_ DESC LIMIT ?)"
            " ORDER BY rowid_ ASC",
            (limit,),
        )
        for payload, reward in rows:
            yield StoredEpisode(decode(Episode, payload), reward)

    def get_meta(self, key: str, default: int = 0) -> int:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return default if row is None else int(row[0])

    def set_meta(self, key: str, value: int) -> None:
        self._db.execute(
            "INSERT INTO meta (key, value) VALUES (?, ?) ON CONFLICT(key) DO UPDATE SET value = excluded.value",
            (key, value),
        )

    def success_rate(self, last: int = 100) -> float | None:
        row = self._db.execute(
            "SELECT AVG(reward), COUNT(reward) FROM"
            " (SELECT reward FROM episodes WHERE reward IS NOT NULL ORDER BY rowid_ DESC LIMIT ?)",
            (last,),
        ).fetchone()
        return None if row[1] == 0 else float(row[0])

    def per_cell(self) -> dict[str, dict[str, int]]:
        """Stored episodes and distinct policy versions per cell."""
        out: dict[str, dict[str, int]] = {}
        for cell, n, versions in self._db.execute(
            "SELECT cell_id, COUNT(*), COUNT(DISTINCT policy_version) FROM episodes GROUP BY cell_id"
        ):
            out[cell] = {"episodes": int(n), "policy_versions": int(versions)}
        return out

    def episode_ids(self) -> set[str]:
        return {r[0] for r in self._db.execute("SELECT episode_id FROM episodes")}
