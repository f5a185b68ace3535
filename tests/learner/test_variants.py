"""Variants end to end in simulation: configuration, trials, a short training run, ``ltdom eval`` and the bench."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from learner.config import LearnerConfig
from learner.trainer import DualSAC
from ltdom.benchmarks.learning import (
    BenchOptions,
    Scenario,
    SimCell,
    UniformPolicy,
    evaluate,
    load_scenarios,
    run,
    sac_settings,
    snapshot,
    targets,
    train_variant,
    wilson,
)
from shared.config import ConfigError, SACConfig, load_config
from shared.messages import Mode
from shared.networks import Variant
from shared.spaces import GRIDS, Selection

BOOK = Scenario("book", {"material": "book"}, "train")


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def test_configs_carry_a_validated_variant() -> None:
    from actor.config import ActorConfig

    assert LearnerConfig(variant="nt").variant == "NT"
    assert ActorConfig(variant="SL").variant == "SL"
    with pytest.raises(ConfigError, match=r"variant: .*unknown policy variant 'XY'"):
        load_config(LearnerConfig, overrides={"variant": "XY"})


def test_wilson_interval_known_values() -> None:
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    lo, hi = wilson(188, 200)  # the paper's 188 of 200 page turns
    assert lo < 0.94 < hi and hi - lo < 0.08


def _on_grid(cmd: np.ndarray, sel: Selection) -> bool:
    g = GRIDS[sel]
    return all(
        np.isclose(v, axis.values()).any()
        for v, axis in zip(cmd[:3], (g.x_mm, g.z_mm, g.theta_deg), strict=True)
    )


@pytest.mark.parametrize("variant", ["ours", "SL", "PB"])
def test_trials_follow_the_loops_and_the_s5_tables(variant: str) -> None:
    cfg = SACConfig()
    policy = snapshot(DualSAC(cfg, variant), cfg, Variant(variant))
    with SimCell(BOOK, 3, "t") as cell:
        eps = [cell.trial(policy, Mode.TRAIN)[0] for _ in range(12)]
    for ep in eps:
        sel = Selection(ep.selection)
        assert _on_grid(ep.command, sel), ep.command
        assert ep.inner_obs.aux.tolist() == [float(sel), 1.0] and ep.outer_obs.aux.tolist() == [0.0, 0.0]
        assert ep.reward == float(ep.layers_lifted == 1)
    if variant == "SL":
        assert {ep.selection for ep in eps} == {int(Selection.COARSE)}
    if variant == "PB":
        assert all(not ep.inner_obs.vis.any() and not ep.inner_obs.pro.any() for ep in eps)
    else:
        assert all(ep.inner_obs.vis.any() and ep.inner_obs.pro.any() for ep in eps)


def test_short_training_run_beats_the_random_policy() -> None:
    """200 episodes on the book with a cheap budget (batch 16, 2 steps, low initial entropy coefficient)."""
    cfg = SACConfig(batch_size=16, gradient_steps=2, ent_coef_init=0.05)
    sac, _curve, _ = train_variant("ours", 0, 200, sac_cfg=cfg, objects=("book",))
    assert sac.updates == 2 * (200 - cfg.learning_starts + 1)
    trained = evaluate(snapshot(sac, cfg, Variant.OURS), [BOOK], 60, seed=0)["book"]["success"]
    random = evaluate(UniformPolicy(0), [BOOK], 60, seed=0)["book"]["success"]
    assert trained >= random + 0.2, (trained, random)


SCENARIO_FILE = """
materials:
  lab_cardstock: {base: printer_paper, bending_n_mm: 9.0, thickness_mm: [0.2, 0.25]}
stacks:
  cardstock_box: {base: printer_paper, pattern: [lab_cardstock], layers: 20}
scenarios:
  - {name: cardstock, material: cardstock_box, group: lab}
  - {name: cardstock_tilted, material: cardstock_box, tilt_deg: 30, group: lab}
  - {name: small_towel, material: towel, sim: {size: small}}
"""


def test_scenario_file_defines_objects_and_bad_files_say_where(tmp_path: Path) -> None:
    f = tmp_path / "lab.yaml"
    f.write_text(SCENARIO_FILE)
    scns = load_scenarios(f)
    assert [s.name for s in scns] == ["cardstock", "cardstock_tilted", "small_towel"]
    assert scns[1].sim == {"material": "cardstock_box", "tilt_deg": 30}
    from hardware.sim.materials import MATERIALS

    assert MATERIALS["lab_cardstock"].thickness_mm == (0.2, 0.25)
    for bad, msg in (
        ("scenarios: []", "non-empty 'scenarios'"),
        ("materials: {x: {base: nope}}\nscenarios: [{name: a}]", r"materials\.x\.base: unknown 'nope'"),
        (
            "materials: {x: {stiffness: 1}}\nscenarios: [{name: a}]",
            r"materials\.x: unknown fields \['stiffness'\]",
        ),
        ("scenarios: [{name: a, material: nothing}]", r"scenarios\[0\] \(a\): material: .*unknown object"),
        ("scenarios: [{name: a, tilt: 3}]", r"unknown keys \['tilt'\]"),
    ):
        f.write_text(bad)
        with pytest.raises(ConfigError, match=msg):
            load_scenarios(f)


def test_eval_command_reports_a_checkpoint_on_a_lab_scenario(tmp_path: Path) -> None:
    from ltdom.cli import app

    cfg = SACConfig(batch_size=8, learning_starts=2)
    sac, curve, _ = train_variant("NT", 1, 12, sac_cfg=cfg, objects=("book",))
    sac.save(tmp_path / "ckpt", {"episodes": 12, "curve": curve.binned(4)})
    pb, _, _ = train_variant("PB", 1, 12, sac_cfg=cfg, objects=("book",))
    pb.save(tmp_path / "pb", {"episodes": 12})
    (tmp_path / "lab.yaml").write_text(SCENARIO_FILE)
    out = tmp_path / "eval"
    res = CliRunner().invoke(
        app,
        [
            "eval",
            "--checkpoint",
            str(tmp_path / "ckpt"),
            "--checkpoint",
            str(tmp_path / "pb"),
            "--scenario",
            str(tmp_path / "lab.yaml"),
            "--trials",
            "6",
            "--out",
            str(out),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "eval.json").read_text())
    assert [p["variant"] for p in doc["policies"]] == ["NT", "PB"] and doc["policies"][0]["episodes"] == 12
    r = doc["policies"][0]["scenarios"]["cardstock_tilted"]
    assert r["trials"] == 6 and r["success"] + r["fail_zero_layers"] + r[
        "fail_multi_layers"
    ] == pytest.approx(1.0)
    assert r["wilson95"][0] <= r["success"] <= r["wilson95"][1]
    for png in ("heatmap.png", "training_curve.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "eval.md").read_text()
    assert "| NT |" in md and "| PB |" in md
    bad = CliRunner().invoke(app, ["eval", "--checkpoint", str(tmp_path / "none"), "--trials", "1"])
    assert bad.exit_code == 2 and "no checkpoint" in bad.output


def test_bench_learning_json_has_the_figures(tmp_path: Path) -> None:
    opts = BenchOptions(
        variants=[Variant.OURS, Variant.SL],
        episodes=12,
        seeds=1,
        trials=4,
        at=6,
        scenarios=[BOOK, Scenario("winter_fabric", {"material": "winter_fabric"}, "train")],
        sac=SACConfig(batch_size=8, learning_starts=2),
        curve_bin=4,
    )
    out = tmp_path / "learning.json"
    result = run(opts, out, log=lambda _: None)
    doc = json.loads(out.read_text())
    assert doc["complete"] and set(doc["final"]) == {"ours", "SL"} == set(doc["at_600"])
    assert set(doc["final"]["ours"]) == {"book", "winter_fabric"}
    assert all(0.0 <= x <= 1.0 for v in doc["final"].values() for x in v.values())
    assert doc["coarse_share"]["SL"] == {"printer_paper": 1.0, "winter_fabric": 1.0}
    assert doc["curves"]["ours"]["episodes"] == [4, 8, 12]
    assert set(doc["random"]) == {"book", "winter_fabric"}
    assert result["final"] == doc["final"]
    assert doc["targets"] and doc["targets"][0]["target"].startswith("ours >= 90 %")
    from ltdom.cli import app

    res = CliRunner().invoke(app, ["bench", "learning-report", str(out)])
    assert (
        res.exit_code == 0
        and "| ours | 0 |" in res.output
        and "Against the benchmark's targets" in res.output
    )
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2")
    res = CliRunner().invoke(app, ["bench", "learning-report", str(bad)])
    assert res.exit_code != 0 and "cannot read a bench learning report" in res.output


def test_bench_learning_takes_sac_settings_and_resumes_only_with_the_same(tmp_path: Path) -> None:
    cfg = sac_settings(["augment_depth_px=2", "explore_uniform=0.3", "net_arch=[32]"])
    assert (cfg.augment_depth_px, cfg.explore_uniform, cfg.net_arch) == (2, 0.3, [32])
    for bad, says in (
        ("augment_depth_px", "expected KEY=VALUE"),
        ("learning_rte=0.1", "no field 'learning_rte'"),
        ("augment_depth_px=-1", "augment_depth_px"),
    ):
        with pytest.raises(ValueError, match=says):
            sac_settings([bad])
    from ltdom.cli import app

    out = tmp_path / "learning.json"
    out.write_text(json.dumps({"sac": SACConfig().model_dump(), "runs": []}))
    res = CliRunner().invoke(
        app, ["bench", "learning", "--out", str(out), "--resume", "--sac", "augment_depth_px=2"]
    )
    assert res.exit_code == 2 and "other SAC settings" in res.output
    res = CliRunner().invoke(app, ["bench", "learning", "--sac", "gamma=2"])
    assert res.exit_code == 2 and "--sac gamma" in res.output
    # a JSON from before encoder_lr_scale existed ran at 1.0, not at today's default
    older = SACConfig().model_dump()
    del older["encoder_lr_scale"]
    out.write_text(json.dumps({"sac": older, "runs": []}))
    res = CliRunner().invoke(app, ["bench", "learning", "--out", str(out), "--resume"])
    assert res.exit_code == 2 and "other SAC settings" in res.output


def test_bench_learning_resumes_only_on_the_same_sim_and_run_lengths(tmp_path: Path) -> None:
    from hardware.sim.version import SIM_VERSION
    from ltdom.cli import app

    out = tmp_path / "learning.json"
    same = {"episodes": 2, "trials_per_scenario": 1, "at_episodes": 600}
    small = ["--episodes", "2", "--trials", "1", "--seeds", "1", "--variants", "PB"]  # quick if not refused
    run = {"variant": "PB", "seed": 0}
    for doc, says in (
        ({"stamp": {"sim_version": "sim-1"}, "runs": [run]}, "ran on sim calibration sim-1"),
        ({"stamp": {"sim_version": SIM_VERSION}, "runs": [{**run, "sim_version": "sim-0"}]}, "sim-0"),
        (
            {**same, "episodes": 900, "stamp": {"sim_version": SIM_VERSION}, "runs": []},
            "episodes 900 (now 2)",
        ),
    ):
        out.write_text(json.dumps({"sac": SACConfig().model_dump(), **same, **doc}))
        res = CliRunner().invoke(app, ["bench", "learning", "--out", str(out), "--resume", *small])
        assert res.exit_code == 2 and says in res.output, res.output


def test_targets_judge_each_comparison_as_the_issue_states_it() -> None:
    objs = ("book", "winter_fabric", "coated_paper", "plastic_paper", "towel", "tshirt", "summer_fabric")

    def row(train: float, unseen: float) -> dict[str, float]:
        return {o: (train if o in ("book", "winter_fabric") else unseen) for o in objs} | {
            "book@tilt30": unseen,
            "winter_fabric@tilt30": unseen,
        }

    doc = {
        "final": {
            "ours": row(0.92, 0.80),
            "OV": row(0.70, 0.60),
            "NT": row(0.85, 0.70),
            "NF": row(0.95, 0.9),
        },
        "at_600": {"ours": row(0.80, 0.60), "SL": row(0.70, 0.55)},
        "coarse_share": {"ours": {"printer_paper": 0.4, "winter_fabric": 0.1}},
    }

    def met(doc: dict[str, Any], prefix: str) -> bool | None:
        found = [t["met"] for t in targets(doc) if t["target"].startswith(prefix)]
        return found[0] if found else None

    assert met(doc, "ours >= 90 % on printer paper")
    assert met(doc, "ours on tshirt within 15 points")  # 80 vs 92: 12 points
    assert met(doc, "ours beats SL by >= 10 points") is False  # 6.4 points
    assert met(doc, "ours beats OV by >= 15 points")  # 84.6 vs 63.6
    assert met(doc, "NT between OV and ours") and met(doc, "NF between OV and ours") is False
    assert met(doc, "the outer loop picks coarse more often on paper")
    assert met(doc, "NA below ours") is None  # no NA runs: left out, not passed
    doc["coarse_share"]["ours"] = {"printer_paper": 0.073, "winter_fabric": 0.067}
    assert met(doc, "the outer loop picks coarse more often on paper") is False  # 0.6 points is noise
    doc["final"]["ours"]["book"] = 0.89
    assert met(doc, "ours >= 90 % on printer paper") is False


def test_a_checkpoint_deploys_to_an_actor_without_a_learner(tmp_path: Path) -> None:
    from shared.policy import DualPolicy, checkpoint_params

    cfg = SACConfig(batch_size=8, learning_starts=2)
    sac, _, _ = train_variant("NF", 2, 10, sac_cfg=cfg, objects=("book",))
    sac.save(tmp_path, {"param_version": 7})
    params = checkpoint_params(tmp_path)
    assert params.variant == "msenc1-NF" and params.version == 7 and params.updates == sac.updates
    actor = DualPolicy(cfg, variant="NF")
    actor.load(params)
    with SimCell(BOOK, 5, "d") as cell:
        ep, _ = cell.trial(actor, Mode.EVAL)
    for loop, obs in (("outer", ep.outer_obs), ("inner", ep.inner_obs)):
        np.testing.assert_allclose(actor.act(loop, obs, deterministic=True), sac.act(loop, obs), atol=1e-6)
    with pytest.raises(ValueError, match="no checkpoint"):
        checkpoint_params(tmp_path / "missing")
