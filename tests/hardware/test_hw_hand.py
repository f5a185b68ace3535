"""Hand and recycler contracts: valve state transitions, stack reset."""

from __future__ import annotations

from hardware.cell import Cell
from hardware.hand.base import Hand, HandState
from hardware.recycler.base import Recycler


def test_hand_transitions(cell: Cell) -> None:
    h = cell.hand
    assert isinstance(h, Hand)
    assert h.state() == HandState(False, False)
    assert h.inflate("index") == HandState(True, False) == h.state()
    assert h.inflate("thumb") == HandState(True, True)
    assert h.deflate("index") == HandState(False, True)
    assert h.deflate() == HandState(False, False)
    assert h.inflate("both") == HandState(True, True)
    assert h.deflate("both") == HandState(False, False)


def test_grasp_in_air_holds_nothing(cell: Cell) -> None:
    cell.hand.inflate("both")
    assert cell.reported_layers() == 0


def test_recycler_resets(cell: Cell) -> None:
    assert isinstance(cell.recycler, Recycler)
    cell.recycler.reset()
    assert cell.scene().layer_index == 0
