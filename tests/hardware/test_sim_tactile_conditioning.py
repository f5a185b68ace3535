"""Tactile conditioning: deadband and box filter; an idle fingertip reads next to nothing, a pressed one its load."""

from __future__ import annotations

import numpy as np

from hardware.arm.base import Pose
from hardware.factory import CellConfig, build_cell
from hardware.sim.world import SimWorld
from hardware.tactile.base import TactileConfig, deadband
from hardware.tactile.sim import SimTactile


def test_deadband_soft_thresholds_and_keeps_the_sign() -> None:
    f = np.array([-0.05, -0.01, 0.0, 0.015, 0.3], dtype=np.float32)
    np.testing.assert_allclose(deadband(f, 0.02), [-0.03, 0.0, 0.0, 0.0, 0.28], atol=1e-7)
    assert deadband(f, 0.0) is f


def quiet(field: np.ndarray) -> bool:
    """What survives the 3-sigma deadband (a few cells, by a few micrometres, then box-averaged) is under 2 um;
    the raw noise peaks near 18 um."""
    return float(np.abs(field).max()) < 0.002


def test_an_untouched_fingertip_reads_zero_and_a_pressed_one_its_load() -> None:
    with build_cell(CellConfig(), "deadband") as cell:
        world = cell.scene_source
        assert isinstance(world, SimWorld)
        raw = SimTactile(TactileConfig(deadband_mm=0.0, smooth_cells=1), world, "thumb").read().field
        assert 0.004 < float(raw.std()) < 0.006 and float(np.abs(raw).max()) > 0.012  # the sensor's noise
        assert quiet(cell.tactile_thumb.read().field)  # with the default one: next to nothing
        top = world.stack_to_world(-20.0, -20.0)

        z = (float(world.surface_mm_at(top)) + 3.0) / 1000
        cell.arm.move_to(Pose((top[0], top[1], z), world.yaw_deg))
        cell.hand.inflate("index")
        pressed = cell.tactile_index.read().field
        cell.hand.deflate("index")
        assert pressed[..., 2].max() > 0.2
        assert quiet(cell.tactile_thumb.read().field)


def test_smooth_box_averages_and_damps_a_weave() -> None:
    import torch

    from hardware.tactile.base import smooth

    rng = np.random.default_rng(0)
    f = rng.normal(size=(25, 25, 3)).astype(np.float32)
    x = torch.from_numpy(f.transpose(2, 0, 1))[None]
    ref = torch.nn.functional.avg_pool2d(
        torch.nn.functional.pad(x, (1, 1, 1, 1), mode="replicate"), 3, stride=1
    )
    np.testing.assert_allclose(smooth(f, 3), ref[0].numpy().transpose(1, 2, 0), atol=1e-6)
    flat = np.full((25, 25, 3), 0.2, dtype=np.float32)
    np.testing.assert_allclose(smooth(flat, 3), flat, atol=1e-7)  # the contact's load survives
    rows = np.arange(25)[:, None, None] * 0.8  # cell centres along alpha, mm
    weave = (0.1 * np.sin(2 * np.pi * rows / 2.0) * np.ones((25, 25, 3))).astype(np.float32)
    inner = slice(2, -2)
    assert np.abs(smooth(weave, 3)[inner]).max() < 0.35 * np.abs(weave[inner]).max()  # a 2 mm weave
    assert smooth(f, 1) is f


def test_conditioning_settings_are_validated_at_start_up() -> None:
    import pytest

    from shared.config import ConfigError, load_config

    for bad in ({"deadband_mm": -0.01}, {"smooth_cells": 0}, {"smooth_cells": 26}, {"smooth_cells": "three"}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            load_config(TactileConfig, overrides=bad)
