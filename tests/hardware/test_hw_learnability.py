"""The sim is learnable: hidden state decides the outcome, so knowing it beats acting blind by far."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from hardware.arm.base import Pose
from hardware.cell import Cell
from hardware.sim.world import SimWorld

MakeCell = Callable[..., Cell]
Truth = Callable[[Cell], SimWorld]
TRIALS = 300


def success_rate(cell: Cell, w: SimWorld, policy: str, rng: np.random.Generator) -> float:
    """Hand at the NOMINAL slip pose (blind to jitter), z from a noisy depth reading; then grasp and lift."""
    ok = 0
    for _ in range(TRIALS):
        if w.remaining < 5:
            cell.recycler.reset()
        cx, cy = w.cfg.corner_xy_m
        z = (w.top_mm() + 3.0 + rng.normal(0.0, w.mat.depth_noise_mm)) / 1000
        slip = cell.arm.move_to(Pose((cx - 0.010, cy - 0.030, z)))
        if policy == "oracle":
            a = w.oracle_action(slip)
        else:  # uniform over the paper's coarse action space (S5)
            a = (rng.uniform(-18.75, 18.75), rng.uniform(-7.5, 7.5), rng.uniform(0.0, 7.5))
        cell.arm.move_relative(*a)
        cell.hand.inflate("both")
        cell.arm.move_relative(0.0, -50.0, 0.0)
        ok += cell.reported_layers() == 1
        cell.hand.deflate("both")
        cell.arm.home()
    return ok / TRIALS


@pytest.mark.parametrize("material", ["printer_paper", "winter_fabric"])
def test_oracle_beats_random(make_cell: MakeCell, truth: Truth, material: str) -> None:
    rates = {}
    for policy in ("oracle", "random"):
        cell = make_cell(material=material, seed=7)
        rates[policy] = success_rate(cell, truth(cell), policy, np.random.default_rng(3))
    assert rates["oracle"] >= 0.95, rates
    assert 0.03 <= rates["random"] <= 0.35, rates
