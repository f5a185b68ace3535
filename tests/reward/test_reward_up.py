"""A run of ``ltdom up`` long enough to use up its stacks: they are reset by themselves, checked, and the run
goes on; the summary shows the resets, and the read identities never disagree with the sim."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console

from ltdom.up import UpOptions, print_summary, up


def test_up_resets_exhausted_stacks_and_continues(tmp_path: Path) -> None:
    opts = UpOptions(
        cells=1,
        episodes=14,
        run_dir=tmp_path / "run",
        timeout_s=240,
        progress=False,
        extra_actor={"hardware": {"sim": {"seed": 5, "material": "book", "stack_layers": 4}}},
    )
    summary = up(opts, Console(stderr=True))
    assert not summary.get("failure"), summary.get("failure")
    assert summary["lost"] == 0 and summary["episodes_stored"] >= 14
    rw = summary["reward"]
    assert rw["resets_sent"]["a"] >= 2, rw  # 4 layers: a reset whenever the last one comes on top
    assert rw["resets"]["a"] >= rw["resets_sent"]["a"], rw  # each one confirmed by reading the first page
    assert rw["disagreements"] == 0 and rw["wrong_vs_sim"] == 0, rw
    assert sum(rw["unknown"].values()) <= 0.25 * sum(rw["judged"].values()), rw
    console = Console(record=True, width=200)
    print_summary(summary, console)
    assert "stack resets a:" in console.export_text()
    assert (tmp_path / "run" / "stacks.yaml").read_text().startswith("stacks:")
