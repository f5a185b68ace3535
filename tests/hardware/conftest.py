"""Contract-suite fixtures: each test runs against every implementation in IMPLEMENTATIONS (sim so far)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from hardware.cell import Cell
from hardware.factory import CellConfig, build_cell
from hardware.sim.world import SimConfig, SimWorld

IMPLEMENTATIONS = ["sim"]
"""Real drivers join this list (behind a marker) once they exist."""

MakeCell = Callable[..., Cell]


@pytest.fixture(params=IMPLEMENTATIONS)
def make_cell(request: pytest.FixtureRequest) -> Iterator[MakeCell]:
    """Factory of cells of one implementation; keyword arguments override SimConfig fields."""
    cells: list[Cell] = []

    def make(**sim: Any) -> Cell:
        cell = build_cell(CellConfig(kind=request.param, sim=SimConfig(**sim)), f"test-{len(cells)}")
        cells.append(cell)
        return cell

    yield make
    for c in cells:
        c.close()


@pytest.fixture
def cell(make_cell: MakeCell) -> Cell:
    return make_cell()


def _world_of(cell: Cell) -> SimWorld:
    src = cell.scene_source
    if not isinstance(src, SimWorld):
        pytest.skip("needs a simulated cell's ground truth")
    return src


@pytest.fixture
def truth() -> Callable[[Cell], SimWorld]:
    """Maps a cell to the hidden SimWorld behind it; tests needing ground truth skip real implementations."""
    return _world_of
