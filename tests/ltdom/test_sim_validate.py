"""``ltdom sim validate``: every check names its band and source, and a sim outside a band fails it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from hardware.sim.version import SIM_VERSION
from ltdom.benchmarks import sim_validate as sv
from ltdom.benchmarks import sim_validate_senses as ss
from ltdom.benchmarks.sensors import material_overrides
from ltdom.commands import sim as sim_cmd

KEYS = {"value", "band", "source", "ok"}


def test_no_sensor_rows_name_the_table_and_hold_their_band() -> None:
    rows = sv.no_sensor(trials=80, states=40)
    assert set(rows) == {f"no_sensor.{k}" for k in sv.PAPER_NO_SENSOR}
    for name, e in rows.items():
        assert KEYS <= set(e), name
        assert "no-sensor table" in e["source"]
        lo, hi = (float(v) for v in e["band"].split("-"))
        assert e["ok"] == (lo <= e["value"] <= hi)
    assert set(rows["no_sensor.unseen_from_book"]["per_object"]) == set(sv.UNSEEN)


def test_an_oracle_that_cannot_reach_the_paper_fails_its_band(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sv, "PAPER_PER_OBJECT", {"book": sv.PAPER_PER_OBJECT["book"]})
    assert sv.oracle_near_paper(80)["oracle.book"]["ok"]
    with material_overrides({"printer_paper": {"adhesion_prob": 0.6}}):  # pages stuck far beyond S3's rate
        bad = sv.oracle_near_paper(80)["oracle.book"]
    assert not bad["ok"] and bad["value"] < 0.89, bad
    assert "S3" in bad["source"]


def _slips(rng: np.random.Generator, n: int, ft_informative: bool) -> ss.Slips:
    """Synthetic slips: success of 3 actions set by one variable touch carries and one the F/T carries."""
    a, b = rng.normal(size=n), rng.normal(size=n)
    touch = np.stack([a + 0.05 * rng.normal(size=n), rng.normal(size=n)], axis=1)
    ft = np.stack([b if ft_informative else rng.normal(size=n), rng.normal(size=n)], axis=1)
    depth = rng.normal(size=(n, 2))
    p = np.stack([a, b, a + b], axis=1)
    return ss.Slips({"depth": list(depth), "touch": list(touch), "ft": list(ft)}, {}, list(p), [], ["x"] * n)


def test_complementarity_passes_when_each_sense_adds_and_fails_when_one_does_not() -> None:
    rng = np.random.default_rng(0)
    good = ss.complementarity(_slips(rng, 400, ft_informative=True))
    assert good["touch_beyond_ft_and_depth"]["ok"] and good["ft_beyond_touch_and_depth"]["ok"], good
    bad = ss.complementarity(_slips(rng, 400, ft_informative=False))
    assert bad["touch_beyond_ft_and_depth"]["ok"] and not bad["ft_beyond_touch_and_depth"]["ok"], bad
    for e in (*good.values(), *bad.values()):
        assert KEYS <= set(e)


def test_leave_one_material_out_r2_tells_a_carried_variable_from_an_uncarried_one() -> None:
    rng = np.random.default_rng(1)
    groups = np.repeat(np.arange(4), 100)
    x = rng.normal(size=(400, 3))
    assert ss.lomo_r2(x, 2.0 * x[:, 0] + 0.1 * rng.normal(size=400), groups) > 0.9
    assert ss.lomo_r2(x, rng.normal(size=400), groups) < 0.1


def test_the_compliance_is_read_from_touch_and_ft_together() -> None:
    """A load only the pair resolves (the F/T's whole load less the pad's that touch reads) is carried by
    ``touch+ft`` and by neither channel alone; every variable's channel is one the check builds."""
    rng = np.random.default_rng(2)
    n = 400
    pad, body = rng.uniform(0.5, 2.0, n), rng.uniform(0.0, 0.5, n)
    features = {
        "depth": list(rng.normal(size=(n, 2))),
        "touch": list(np.stack([pad + 0.01 * rng.normal(size=n), rng.normal(size=n)], axis=1)),
        "ft": list(np.stack([pad + body + 0.01 * rng.normal(size=n), rng.normal(size=n)], axis=1)),
    }
    feats = ss.channels(features)
    assert set(ss.HIDDEN.values()) <= set(feats)
    assert ss.HIDDEN["compliance_mm_n"] == "touch+ft"
    groups = np.repeat(np.arange(4), n // 4)
    r2 = {k: ss.lomo_r2(feats[k], body, groups) for k in ("touch", "ft", "touch+ft")}
    assert r2["touch+ft"] > 0.9 and r2["touch"] < 0.2 and r2["ft"] < 0.5, r2


def _fake(ok: bool) -> dict[str, Any]:
    e = sv.entry(0.5, "0.4-0.6", "a source", ok)
    return {
        "identifiability": {"v": e},
        "complementarity": {},
        "bands": {"b": e},
        "ok": ok,
        "failed": [] if ok else ["bands.b"],
    }


@pytest.mark.parametrize("ok", [True, False])
def test_the_command_writes_the_stamped_file_and_exits_1_on_a_failed_check(
    ok: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(sv, "sim_validate", lambda *a, **k: _fake(ok))
    out = tmp_path / "v.json"
    res = CliRunner().invoke(sim_cmd.app, ["validate", "--json", "--out", str(out), "--quick"])
    assert res.exit_code == (0 if ok else 1), res.output
    doc = json.loads(out.read_text())
    assert {"stamp", "identifiability", "complementarity", "bands"} <= set(doc)
    assert doc["stamp"]["sim_version"] == SIM_VERSION
    if not ok:
        assert "bands.b" in res.output
