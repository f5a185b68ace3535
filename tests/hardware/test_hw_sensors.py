"""F/T and tactile contracts: shapes, finiteness, contact response, injected faults raise typed errors."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from hardware.arm.base import Pose
from hardware.cell import Cell
from hardware.errors import InvalidReading, StaleData
from hardware.ft.base import ForceTorque
from hardware.sim.world import SimWorld
from hardware.tactile.base import Tactile

MakeCell = Callable[..., Cell]
Truth = Callable[[Cell], SimWorld]


def slip_pose(w: SimWorld, inside_mm: float = 10.0, standoff_mm: float = 3.0, down_mm: float = 30.0) -> Pose:
    """Hand above the top layer, inside_mm from the right edge, down_mm below the top edge, alpha along the edge normal."""
    xy = w.stack_to_world(-inside_mm, -down_mm)
    z = (float(w.surface_mm_at(xy)) + standoff_mm) / 1000
    return Pose((xy[0], xy[1], z), w.yaw_deg)


def test_ft_shapes_and_free_space(cell: Cell) -> None:
    assert isinstance(cell.ft, ForceTorque)
    a, b = cell.ft.read(), cell.ft.read()
    assert a.values.shape == (6,) and np.isfinite(a.values).all()
    assert b.timestamp > a.timestamp
    assert np.abs(a.values[:3]).max() < 0.2  # hand at home: no contact


def test_ft_grows_with_press(make_cell: MakeCell, truth: Truth) -> None:
    cell = make_cell()
    w = truth(cell)
    cell.arm.move_to(slip_pose(w, inside_mm=25.0))
    cell.hand.inflate("index")
    f_light = cell.ft.read().values
    cell.arm.move_relative(0.0, 2.0, 0.0)
    f_hard = cell.ft.read().values
    assert f_hard[2] > f_light[2] > 0.5  # f_gamma: pressing into the stack
    assert f_hard[0] < 0  # slip drag opposes alpha
    cell.hand.deflate("index")
    cell.arm.home()
    assert abs(cell.ft.read().values[2]) < 0.2


def test_ft_bias(cell: Cell) -> None:
    cell.ft.bias()
    assert np.abs(cell.ft.read().values).max() < 0.1


def test_ft_faults(make_cell: MakeCell) -> None:
    with pytest.raises(InvalidReading):
        make_cell(ft_nan_prob=1.0).ft.read()
    with pytest.raises(StaleData):
        make_cell(ft_stale_prob=1.0).ft.read()


def test_tactile_shapes(cell: Cell) -> None:
    for t, name in ((cell.tactile_index, "index"), (cell.tactile_thumb, "thumb")):
        assert isinstance(t, Tactile) and t.finger == name
        fr = t.read()
        assert fr.field.shape == (25, 25, 3) and fr.field.dtype == np.float32
        assert fr.raw.dtype == np.uint8 and np.isfinite(fr.field).all()
        assert np.abs(fr.field).max() < 0.05  # no contact


def test_tactile_slip_and_edge(make_cell: MakeCell, truth: Truth) -> None:
    cell = make_cell()
    w = truth(cell)
    cell.arm.move_to(slip_pose(w, inside_mm=30.0))
    cell.hand.inflate("index")
    inside = cell.tactile_index.read().field
    cell.hand.deflate("index")
    cell.arm.move_to(
        slip_pose(w, inside_mm=6.0)
    )  # slides to ~2 mm from the edge: far rows (+alpha) see nothing
    cell.hand.inflate("index")
    edge = cell.tactile_index.read().field
    assert inside[..., 2].max() > 0.2
    assert np.abs(edge[-8:, :, 2]).max() < 0.05 < edge[:8, :, 2].max()
    assert edge[..., 2].sum() < inside[..., 2].sum()
    assert np.abs(cell.tactile_thumb.read().field).max() < 0.05


def test_tactile_depends_on_material(make_cell: MakeCell, truth: Truth) -> None:
    near, far = [], []
    for m in ("coated_paper", "winter_fabric"):
        cell = make_cell(material=m)
        w = truth(cell)
        for poses, out in (((8.0, 8.0), near), ((30.0, 30.0), far)):
            cell.arm.move_to(slip_pose(w, inside_mm=poses[0], standoff_mm=2.0, down_mm=poses[1]))
            cell.hand.inflate("index")
            out.append(cell.tactile_index.read().field)
            cell.hand.deflate("index")
    shear = [np.abs(f[..., 0]).sum() / f[..., 2].sum() for f in near]
    assert shear[1] > 1.3 * shear[0]  # at the corner the fabric's top layer drags harder over the next
    assert far[1][..., 2].max() > 0.1 and far[0][..., 2].max() > 0.1  # in contact far from the edges too


def test_tactile_stall(make_cell: MakeCell) -> None:
    with pytest.raises(StaleData):
        make_cell(tactile_stall_prob=1.0).tactile_index.read()
