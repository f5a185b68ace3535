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


def slip_pose(w: SimWorld, inside_mm: float = 10.0, standoff_mm: float = 3.0) -> Pose:
    """Hand above the top layer, inside_mm from the right edge, 30 mm below the corner, alpha = +x."""
    _, _, x1, y1 = w.rect()
    return Pose((x1 - inside_mm / 1000, y1 - 0.030, (w.top_mm() + standoff_mm) / 1000))


def test_ft_shapes_and_free_space(cell: Cell) -> None:
    assert isinstance(cell.ft, ForceTorque)
    a, b = cell.ft.read(), cell.ft.read()
    assert a.values.shape == (6,) and np.isfinite(a.values).all()
    assert b.timestamp > a.timestamp
    assert np.abs(a.values[:3]).max() < 0.2  # hand at home: no contact


def test_ft_grows_with_press(make_cell: MakeCell, truth: Truth) -> None:
    cell = make_cell()
    w = truth(cell)
    cell.arm.move_to(slip_pose(w))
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
    cell.arm.move_to(slip_pose(w, inside_mm=0.0))  # overhangs: far rows (+alpha) see nothing
    cell.hand.inflate("index")
    edge = cell.tactile_index.read().field
    assert inside[..., 2].max() > 0.2
    assert np.abs(edge[-8:, :, 2]).max() < 0.05 < edge[:8, :, 2].max()
    assert np.abs(cell.tactile_thumb.read().field).max() < 0.05


def test_tactile_depends_on_material(make_cell: MakeCell, truth: Truth) -> None:
    fields = []
    for m in ("printer_paper", "winter_fabric"):
        cell = make_cell(material=m)
        cell.arm.move_to(slip_pose(truth(cell), inside_mm=30.0, standoff_mm=2.0))
        cell.hand.inflate("index")
        fields.append(cell.tactile_index.read().field)
    shear = [np.abs(f[..., 0]).sum() / f[..., 2].sum() for f in fields]
    assert shear[1] > 1.5 * shear[0]  # fabric grips harder


def test_tactile_stall(make_cell: MakeCell) -> None:
    with pytest.raises(StaleData):
        make_cell(tactile_stall_prob=1.0).tactile_index.read()
