"""Slip network training: a tiny run writes resumable state and weights, and resumes where it stopped."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from actor.slip.network import load_weights
from actor.slip.train import TrainConfig, TrainSet, loss_fn, train

REPO = Path(__file__).resolve().parents[2]


def _cfg(out: Path, epochs: float) -> TrainConfig:
    return TrainConfig(
        images=6, synthetic_share=0.5, epochs=epochs, batch=2, crop=64, out=out, checkpoint_every=2, threads=1
    )


def test_tiny_training_run_resumes(tmp_path: Path) -> None:
    out = tmp_path / "run"
    first = train(_cfg(out, epochs=0.5))  # 2 * 6 / 2 = 6 steps per epoch -> 3 steps
    assert first["steps"] == 3 and first["finished"]
    assert (out / "state.pt").is_file() and (out / "dataset.npz").is_file()
    _, meta = load_weights(out / "slipnet.safetensors")
    assert meta["step"] == "3"
    ts = TrainSet.load(out / "dataset.npz")
    assert len(ts) == 6 and set(ts.kinds) <= {"book", "shirt", "pancake", "bag"}
    second = train(_cfg(out, epochs=1.0))  # same run, longer: resumes at step 3, ends at 6
    assert second["steps"] == 6
    steps = [json.loads(line)["step"] for line in (out / "log.jsonl").read_text().splitlines()]
    assert steps == [2, 3, 4, 6]


def test_weighted_bce_prefers_the_target() -> None:
    target = torch.zeros(1, 1, 4, 4)
    target[0, 0, 1, 2] = 1.0
    good = torch.full((1, 1, 4, 4), -5.0)
    good[0, 0, 1, 2] = 5.0
    bad = torch.full((1, 1, 4, 4), -5.0)
    assert loss_fn(good, target, 40.0) < loss_fn(bad, target, 40.0)
    assert np.isfinite(float(loss_fn(bad, target, 0.0)))


def test_rotations_sampled_half_nearest_a_quarter_ninety_degrees_away() -> None:
    from collections import Counter

    from actor.slip.geometry import DIRECTIONS_DEG, nearest_rotation
    from actor.slip.train import pick_rotation

    rng = np.random.default_rng(0)
    for direction in (0.0, -80.0, 70.0):
        best = nearest_rotation(direction)
        twins = {k for k in (best - 6, best + 6) if 0 <= k < len(DIRECTIONS_DEG)}
        n = 4000
        c = Counter(pick_rotation(direction, rng) for _ in range(n))
        random_share = 0.25 / len(DIRECTIONS_DEG)
        assert abs(c[best] / n - (0.5 + random_share)) < 0.03
        assert abs(sum(c[k] for k in twins) / n - (0.25 + random_share * len(twins))) < 0.03
        assert set(c) == set(range(len(DIRECTIONS_DEG)))  # every rotation still appears


class _RimPlanner:
    """Answers each held-out pancake with a chosen rim point and direction, computed from the same scene."""

    def __init__(self, seed: int, point_at: float, claim: float) -> None:
        self.seed, self.i, self.point_at, self.claim = seed, 0, point_at, claim

    def plan(self, frame: object, hand_eye: object) -> object:
        from types import SimpleNamespace

        from actor.slip.data import annotate, synthetic_scene

        rng = np.random.default_rng([self.seed, self.i])
        sc = synthetic_scene(rng, self.seed * 7 + self.i, ("pancake",), None, sim_share=0.5)
        self.i += 1
        assert sc.spec is not None
        p, _ = annotate(sc.spec, None, self.point_at)
        return SimpleNamespace(
            point_world=np.array([p[0], p[1], sc.spec.top_mm / 1000.0]), direction_deg=self.claim
        )


def test_a_disc_is_scored_against_its_label_in_the_chosen_direction_and_must_slip_outwards() -> None:
    from actor.slip.train import evaluate

    right = evaluate(_RimPlanner(77, 30.0, 30.0), n=4, seed=77, kinds=("pancake",))
    assert right["point_within_10mm"] == 1.0 and right["direction_within_15deg"] == 1.0
    assert right["per_kind"]["pancake"]["point_within_10mm_of_direction0_member"] == 0.0
    # the rim point at 30 degrees but a slip along 0: neither the point nor the direction is right
    wrong = evaluate(_RimPlanner(77, 30.0, 0.0), n=4, seed=77, kinds=("pancake",))
    assert wrong["point_within_10mm"] == 0.0 and wrong["direction_within_15deg"] == 0.0


def test_a_training_set_without_disc_labels_is_refused_with_a_way_out(tmp_path: Path) -> None:
    import pytest

    old = tmp_path / "dataset.npz"
    np.savez_compressed(
        old,
        packed=np.zeros((1, 4, 1), np.uint8),
        width=8,
        uv=np.zeros((1, 2)),
        direction=np.zeros(1),
        kinds=np.array(["book"]),
    )
    with pytest.raises(ValueError, match=r"older ltdom.*new --out"):
        TrainSet.load(old)
