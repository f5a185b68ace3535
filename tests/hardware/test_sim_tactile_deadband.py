"""The tactile deadband: a fingertip out of contact reads next to nothing, one in contact keeps its signal."""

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
    """At most 1 % of the cells survive the 3-sigma deadband, each by a few micrometres."""
    return bool(np.count_nonzero(field) < 0.01 * field.size) and float(np.abs(field).max()) < 0.01


def test_an_untouched_fingertip_reads_zero_and_a_pressed_one_its_load() -> None:
    with build_cell(CellConfig(), "deadband") as cell:
        world = cell.scene_source
        assert isinstance(world, SimWorld)
        raw = SimTactile(TactileConfig(deadband_mm=0.0), world, "thumb").read().field
        assert 0.002 < float(raw.std()) < 0.02  # without the deadband: the sensor's noise
        assert quiet(cell.tactile_thumb.read().field)  # with the default one: next to nothing
        top = world.stack_to_world(-20.0, -20.0)

        z = (float(world.surface_mm_at(top)) + 3.0) / 1000
        cell.arm.move_to(Pose((top[0], top[1], z), world.yaw_deg))
        cell.hand.inflate("index")
        pressed = cell.tactile_index.read().field
        cell.hand.deflate("index")
        assert pressed[..., 2].max() > 0.2
        assert quiet(cell.tactile_thumb.read().field)
