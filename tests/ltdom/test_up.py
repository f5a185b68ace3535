"""The real multi-process system on loopback: learner, two sim cells, reward service."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path


def test_up_stores_every_episode_exactly_once_with_changing_parameters(tmp_path: Path) -> None:
    summary_path = tmp_path / "s.json"
    run_dir = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "ltdom",
            "up",
            "--cells",
            "2",
            "--episodes",
            "40",
            "--summary",
            str(summary_path),
            "--run-dir",
            str(run_dir),
            "--timeout-s",
            "240",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads(summary_path.read_text())
    assert s["cells"] == ["a", "b"]
    assert s["episodes_stored"] >= 40
    assert s["lost"] == 0
    assert sum(s["episodes_produced"].values()) == s["episodes_stored"]
    assert all(n > 0 for n in s["episodes_produced"].values())
    assert s["param_version"] >= 1
    assert all(v >= 2 for v in s["policy_versions_used"].values()), s["policy_versions_used"]
    assert set(s["exit_codes"].values()) == {0}

    # exactly once, checked independently of the summary code: every produced id stored once
    store = sqlite3.connect(run_dir / "data" / "learner" / "episodes.sqlite")
    stored = [r[0] for r in store.execute("SELECT episode_id FROM episodes")]
    assert len(stored) == len(set(stored))
    produced: list[str] = []
    for cell in ("a", "b"):
        spool = sqlite3.connect(run_dir / "data" / "cells" / cell / "spool.sqlite")
        produced += [r[0] for r in spool.execute("SELECT episode_id FROM produced")]
        assert spool.execute("SELECT COUNT(*) FROM pending").fetchone()[0] == 0
    assert sorted(produced) == sorted(stored)
    # actors acted with parameters the learner published, and versions only increase within a cell
    for cell in ("a", "b"):
        versions = [
            r[0]
            for r in store.execute(
                "SELECT policy_version FROM episodes WHERE cell_id = ? ORDER BY seq", (cell,)
            )
        ]
        assert versions == sorted(versions)
    # one Rerun recording per process
    assert {Path(p).name for p in s["recordings"]} == {"learner.rrd", "cell-a.rrd", "cell-b.rrd"}
