"""docs/sim-provenance.md is what the registry renders, and the sensitivity measures what it says."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import typer

from hardware.sim import provenance as pv
from hardware.sim import provenance_literals as pl
from ltdom.benchmarks import sim_provenance as page
from ltdom.benchmarks import sim_sensitivity as sens
from ltdom.commands import REPO
from ltdom.commands.sim_provenance import provenance


def test_the_committed_page_is_what_the_registry_renders() -> None:
    committed = (REPO / page.PAGE).read_text()
    assert committed == page.render(page.load_sensitivity(REPO)), (
        "docs/sim-provenance.md is stale: run `ltdom sim provenance`"
    )


def test_the_page_shows_every_constant_with_its_value_and_kind() -> None:
    text = page.render(None)
    assert "| `thickness_mm` | (0.05, 0.1) | mm | paper | Table S6" in text
    assert "`trial.SLIP_STANDOFF_MM` | 3 | mm | paper" in text
    assert "not measured yet" in text
    for name in pv.constants():
        short = name.split(".", 2)[-1] if name.split(".")[0] in ("material", "stack") else name
        assert f"| `{short}` |" in text, name


def test_check_mode_fails_on_a_stale_page_and_passes_on_a_fresh_one(tmp_path: Path) -> None:
    out = tmp_path / "p.md"
    out.write_text("old\n")
    with pytest.raises(typer.Exit) as stale:
        provenance(check=True, page_path=out)
    assert stale.value.exit_code == 1
    out.write_text(page.render(page.load_sensitivity(REPO)))
    with pytest.raises(typer.Exit) as fresh:
        provenance(check=True, page_path=out)
    assert fresh.value.exit_code == 0


def _pick(x: float, held: int, p: float = 0.9, p_ref: float | None = None) -> sens.Pick:
    return sens.Pick(True, np.array([x, 0.0, 0.0]), p, held, p_ref)


def test_compare_counts_fine_steps_and_stops_at_the_first_divergent_outcome() -> None:
    base = [[_pick(-7.5, 1), _pick(-2.5, 1), _pick(2.5, 1)]]
    other = [[_pick(-2.5, 0, 0.8, 0.6), _pick(-2.5, 1), _pick(7.5, 1)]]
    got = sens.compare(base, other)
    assert got["states"] == 1  # the first trial's outcomes differ: the stacks part after it
    assert got["mean_steps"] == 1.0  # 5 mm along x is one fine step
    assert got["mean_regret"] == pytest.approx(0.2)


def test_sensitivity_moves_the_cell_for_the_reach_and_not_for_the_lift_height() -> None:
    got = sens.sensitivity(
        seeds=1,
        trials=3,
        only=("sim.physics.REACH_MM", "sim.world.LIFT_M", "material.printer_paper.color_bgr"),
        objects=["book"],
    )
    reach = got["constants"]["sim.physics.REACH_MM"]["x0.5"]
    assert reach["states"] >= 1 and reach["mean_steps"] >= 1.0
    lift = got["constants"]["sim.world.LIFT_M"]
    assert lift["x0.5"]["mean_steps"] == 0.0 and lift["x1.5"]["mean_steps"] == 0.0
    assert "colour image" in got["not_measured"]["material.printer_paper.color_bgr"]


def test_every_assumption_is_measured_or_says_why_not() -> None:
    values = pv.constants()
    measured = set(sens.measurable(pv.registry(), values))
    for name, e in pv.registry().items():
        if name in values and e.kind == "assumption" and name not in measured:
            assert sens.why_not(name, e, values[name]), name


def test_merge_keeps_the_other_constants_and_records_each_ones_commit() -> None:
    old = {
        "stamp": {"commit": "aaa"},
        "config": {"seeds": 3},
        "cpu_s": 10.0,
        "constants": {"a.X": {"value": 1.0}, "a.Y": {"value": 2.0}},
        "not_measured": {"a.Z": "zero"},
    }
    new = {"config": {"seeds": 3, "only": ["a.Y", "a.Z"]}, "cpu_s": 1.0, "constants": {"a.Z": {"value": 3.0}}}
    new["not_measured"] = {"a.Y": "now a flag"}
    got = sens.merge(old, new, "bbb")
    assert got["constants"] == {
        "a.X": {"value": 1.0, "commit": "aaa"},
        "a.Z": {"value": 3.0, "commit": "bbb"},
    }
    assert got["not_measured"] == {"a.Y": "now a flag"}
    assert [r["commit"] for r in got["runs"]] == ["aaa", "bbb"]
    assert got["cpu_s"] == 11.0
    pruned = sens.merge(old, new, "bbb", known={"a.Z", "a.Y"})  # a.X left the code
    assert set(pruned["constants"]) == {"a.Z"} and set(pruned["not_measured"]) == {"a.Y"}


def test_check_mode_fails_on_a_number_planted_in_a_sim_module(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "p.md"
    out.write_text(page.render(page.load_sensitivity(REPO)))
    original = pl.module_source
    planted = original("hardware.sim.stacks").replace(
        "* (1.0 + THICKNESS_CV * float(", "* (1.0 + 0.031 * float("
    )
    monkeypatch.setattr(pl, "module_source", lambda m: planted if m == "hardware.sim.stacks" else original(m))
    with pytest.raises(typer.Exit) as failed:
        provenance(check=True, page_path=out)
    assert failed.value.exit_code == 1
    assert "hardware.sim.stacks:" in capsys.readouterr().err
