"""Where each cell's stack stands, kept in SQLite so that a restarted reward service resumes the sequence."""

from __future__ import annotations

import sqlite3
import threading
import time
from pathlib import Path

SCHEMA = """
CREATE TABLE IF NOT EXISTS positions (
    cell_id TEXT PRIMARY KEY,
    stack_id TEXT NOT NULL,
    next_layer INTEGER NOT NULL,
    stack_layers INTEGER NOT NULL,
    updated_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS judgements (
    episode_id TEXT PRIMARY KEY,
    cell_id TEXT NOT NULL,
    stack_id TEXT NOT NULL,
    layer_index INTEGER NOT NULL,
    reward REAL,
    layers_lifted INTEGER,
    judged_at REAL NOT NULL
);
"""


class Registry:
    def __init__(self, path: str | Path) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.executescript(SCHEMA)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def record(
        self,
        episode_id: str,
        cell_id: str,
        stack_id: str,
        layer_index: int,
        stack_layers: int,
        reward: float | None,
        layers: int | None,
    ) -> int:
        """Store a judgement and advance the cell's position; returns the next expected layer index.

        A repeated episode id (a retried query) returns the same answer without advancing twice.
        """
        now = time.time()
        with self._lock:
            cur = self._db.cursor()
            cur.execute("BEGIN IMMEDIATE")
            cur.execute(
                "INSERT OR IGNORE INTO judgements VALUES (?, ?, ?, ?, ?, ?, ?)",
                (episode_id, cell_id, stack_id, layer_index, reward, layers, now),
            )
            fresh = cur.rowcount == 1
            nxt = layer_index + (layers or 0)
            if fresh:
                cur.execute(
                    "INSERT INTO positions VALUES (?, ?, ?, ?, ?) ON CONFLICT(cell_id) DO UPDATE SET"
                    " stack_id = excluded.stack_id, next_layer = excluded.next_layer,"
                    " stack_layers = excluded.stack_layers, updated_at = excluded.updated_at",
                    (cell_id, stack_id, nxt, stack_layers, now),
                )
            cur.execute("COMMIT")
        return nxt
