"""A run of ``ltdom up`` long enough to use up its stacks: they are reset by themselves, checked, and the run
goes on; the summary shows the resets, and the read identities never disagree with the sim."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from rich.console import Console

from ltdom.up import UpOptions, print_summary, up


@pytest.mark.slow
def test_up_resets_exhausted_stacks_and_continues(tmp_path: Path) -> None:
    opts = UpOptions(
        cells=2,
        episodes=24,
        run_dir=tmp_path / "run",
        timeout_s=240,
        progress=False,
        extra_actor={"hardware": {"sim": {"seed": 5, "material": "book", "stack_layers": 4}}},
    )
    summary = up(opts, Console(stderr=True))
    assert not summary.get("failure"), summary.get("failure")
    assert summary["lost"] == 0 and summary["episodes_stored"] >= 24
    rw = summary["reward"]
    for c in ("a", "b"):
        assert rw["resets_sent"][c] >= 1, rw  # 4 layers: a reset whenever the last one comes on top
        assert rw["resets"][c] >= rw["resets_sent"][c], rw  # each one confirmed by reading the first page
    assert rw["disagreements"] == 0 and rw["wrong_vs_sim"] == 0, rw
    # the only unknowns: grasps that took every remaining layer, leaving nothing on the plane to read
    db = sqlite3.connect(tmp_path / "run" / "data" / "reward" / "registry.sqlite")
    unknown = db.execute(
        "SELECT position_before, reported_layers FROM judgements WHERE purpose = 'judge' AND reward IS NULL"
    ).fetchall()
    assert all(before + held >= 4 for before, held in unknown), unknown
    console = Console(record=True, width=200)
    print_summary(summary, console)
    assert "stack resets a:" in console.export_text()
    assert (tmp_path / "run" / "stacks.yaml").read_text().startswith("stacks:")
