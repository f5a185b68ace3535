"""`ltdom slip show|eval` and `ltdom bench slip` end to end on a tiny (untrained) network."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest
import torch
from typer.testing import CliRunner

from actor.slip.network import SlipNet, save_weights
from ltdom.cli import app

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(1)
    path = tmp_path_factory.mktemp("slip") / "w.safetensors"
    save_weights(SlipNet(), path)
    return path


def test_show_writes_mask_maps_and_slip(tmp_path: Path, weights: Path) -> None:
    out = tmp_path / "show.png"
    ann = REPO / "data/slip/default/bag_00.json"
    res = CliRunner().invoke(app, ["slip", "show", str(ann), "-w", str(weights), "--out", str(out)])
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    assert info["png"] == str(out) and -90 <= info["direction_deg"] <= 75
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] == 4 * 320 and img.shape[0] > 3 * 240


@pytest.mark.slow
def test_eval_and_bench_report_their_figures(tmp_path: Path, weights: Path) -> None:
    res = CliRunner().invoke(
        app, ["slip", "eval", "-w", str(weights), "--scenes", "2", "--json", "--threads", "1"]
    )
    assert res.exit_code == 0, res.output
    figures = json.loads(res.output)
    assert 0.0 <= figures["point_within_10mm"] <= 1.0 and 0.0 <= figures["direction_within_15deg"] <= 1.0
    assert figures["scenes"] == 2
    out = tmp_path / "bench.json"
    res = CliRunner().invoke(
        app, ["bench", "slip", "-w", str(weights), "--scenes", "1", "--json", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    bench = json.loads(out.read_text())
    for key in ("fast_p50_ms", "fast_p99_ms", "reference_p50_ms", "agree_2px"):
        assert key in bench
    assert bench["fast_p50_ms"] > 0 and 0.0 <= bench["agree_2px"] <= 1.0
