"""Cell: safety exit, the actor's exact trial sequence, config strictness."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from pydantic import ValidationError

from hardware.arm.base import Pose
from hardware.cell import Cell
from hardware.factory import CellConfig, build_cell
from hardware.hand.base import HandState
from hardware.sim.world import SimConfig, SimWorld

MakeCell = Callable[..., Cell]
Truth = Callable[[Cell], SimWorld]


def test_exit_deflates_and_stops_when_body_raises(cell: Cell, truth: Truth) -> None:
    w = truth(cell)
    with pytest.raises(RuntimeError, match="boom"), cell as c:
        c.arm.move_to(Pose((0.0, 0.0, 0.1)))
        c.hand.inflate("both")
        raise RuntimeError("boom")
    assert cell.hand.state() == HandState(False, False)
    assert w.arm_stopped


def test_exit_survives_a_failing_device(cell: Cell) -> None:
    def broken() -> None:
        raise OSError("arm link lost")

    cell.arm.stop = broken  # type: ignore[method-assign]
    cell.hand.inflate("both")
    with pytest.raises(OSError, match="arm link lost"), cell:
        pass
    assert cell.hand.state() == HandState(False, False)


def test_safe_stop(cell: Cell, truth: Truth) -> None:
    cell.hand.inflate("index")
    assert cell.safe_stop() == []
    assert cell.hand.state() == HandState(False, False) and truth(cell).arm_stopped


def actor_trial(cell: Cell, w: SimWorld, action: Callable[[Pose], tuple[float, float, float]]) -> int | None:
    """The sequence documented in hardware.cell, the slip pixel 12 px inside the seen corner (as the actor)."""
    frame = cell.camera.capture()
    corner = w.stack_to_world(0.0, 0.0)
    uc, vc = w.project_world(np.array([*corner, w.top_mm() / 1000]))
    u, v = int(np.floor(uc)) - 12, int(np.ceil(vc)) + 12  # ~8 mm inside along the diagonal at 0.4 m
    d = float(np.median(frame.depth[v - 2 : v + 3, u - 2 : u + 3]))
    p_w = cell.camera_to_world(frame.intrinsics.deproject(u, v, d))
    slip = cell.arm.move_to(Pose.at(p_w + np.array([0.0, 0.0, 0.003]), yaw_deg=0.0))
    cell.hand.inflate("index")
    ind, thu, ft = cell.tactile_index.read(), cell.tactile_thumb.read(), cell.ft.read()
    assert ind.field.shape == thu.field.shape == (25, 25, 3) and ft.values[2] > -0.5
    cell.hand.deflate("index")
    cell.arm.move_relative(*action(slip))
    cell.hand.inflate("both")
    cell.arm.move_relative(0.0, -50.0, 0.0)
    cell.camera.capture()
    held = cell.reported_layers()
    cell.hand.deflate("both")
    cell.arm.home()
    if cell.scene().layer_index >= cell.scene().stack_layers:
        cell.recycler.reset()
    return held


def test_actor_sequence_with_oracle(make_cell: MakeCell, truth: Truth) -> None:
    with make_cell(stack_layers=8) as cell:
        w = truth(cell)
        results, recycles = [], 0
        for _ in range(40):
            before = cell.scene().layer_index
            held = actor_trial(cell, w, w.oracle_action)
            assert held is not None
            results.append(held)
            after = cell.scene().layer_index
            recycles += after == 0
            assert after == (before + held if before + held < 8 else 0)
        assert results.count(1) >= 36 and recycles >= 3


def test_page_number_changes_after_a_turn(make_cell: MakeCell, truth: Truth) -> None:
    cell = make_cell()
    w = truth(cell)
    before = cell.camera.capture().color
    seq_before = w.scene()
    held = actor_trial(cell, w, w.oracle_action)
    after = cell.camera.capture().color
    assert held == 1 and cell.scene().layer_index == 1 == seq_before.layer_index + 1
    assert not np.array_equal(before, after)


def test_config_is_strict() -> None:
    with pytest.raises(ValidationError):
        CellConfig.model_validate({"sim": {"nope": 1}})
    with pytest.raises(ValidationError):
        SimConfig(material="cardboard")
    for model in (CellConfig, SimConfig):
        for name, f in model.model_fields.items():
            assert f.description, f"{model.__name__}.{name} has no docstring"


def test_cells_differ_by_id() -> None:
    a, b = build_cell(CellConfig(), "a"), build_cell(CellConfig(), "b")
    assert a.scene().stack_id != b.scene().stack_id
    assert not np.array_equal(a.camera.capture().depth, b.camera.capture().depth)
