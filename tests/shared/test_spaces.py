"""Observation and action spaces, the S5 discretization and the selection/aux convention."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from shared.messages import Observation
from shared.spaces import (
    COARSE,
    FINE,
    GRIDS,
    OBS_BOUND,
    OBS_SHAPES,
    SELECTION_RAW,
    ActionGrid,
    Axis,
    Command,
    Selection,
    aux_inner,
    aux_outer,
    commanded_raw,
    discretize,
    inner_action_space,
    observation_space,
    outer_action_space,
    select,
)

FINE_VALUES = {
    "x_mm": [-7.5, -2.5, 2.5, 7.5],
    "z_mm": [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0],
    "theta_deg": [0.0, 1.0, 2.0, 3.0],
}
COARSE_VALUES = {
    "x_mm": [-18.75, -6.25, 6.25, 18.75],
    "z_mm": [-7.5, -5.0, -2.5, 0.0, 2.5, 5.0, 7.5],
    "theta_deg": [0.0, 2.5, 5.0, 7.5],
}
AXES = ("x_mm", "z_mm", "theta_deg")


def test_fine_grid_values() -> None:
    for name in AXES:
        np.testing.assert_allclose(getattr(FINE, name).values(), FINE_VALUES[name])
    assert (FINE.x_mm.step, FINE.z_mm.step, FINE.theta_deg.step) == (5.0, 1.0, 1.0)


def test_coarse_grid_is_fine_scaled_by_2_5_with_the_same_counts() -> None:
    for name in AXES:
        fine, coarse = getattr(FINE, name), getattr(COARSE, name)
        assert coarse.count == fine.count
        np.testing.assert_allclose(coarse.values(), COARSE_VALUES[name])
        np.testing.assert_allclose(coarse.values(), 2.5 * fine.values())
    assert (COARSE.x_mm.step, COARSE.z_mm.step, COARSE.theta_deg.step) == (12.5, 2.5, 2.5)
    assert GRIDS == {Selection.COARSE: COARSE, Selection.FINE: FINE}


@pytest.mark.parametrize("selection", list(Selection))
def test_raw_ends_map_to_range_ends(selection: Selection) -> None:
    values = FINE_VALUES if selection is Selection.FINE else COARSE_VALUES
    lo = discretize(np.array([-1.0, -1.0, -1.0, -1.0]), selection)
    hi = discretize(np.array([1.0, 1.0, 1.0, 1.0]), selection)
    assert (lo.x_mm, lo.z_mm, lo.theta_deg) == tuple(values[a][0] for a in AXES)
    assert (hi.x_mm, hi.z_mm, hi.theta_deg) == tuple(values[a][-1] for a in AXES)
    assert lo.omega is False and hi.omega is True


@pytest.mark.parametrize("selection", list(Selection))
def test_every_grid_value_is_reachable_from_its_raw_point(selection: Selection) -> None:
    grid = GRIDS[selection]
    for axis_index, name in enumerate(AXES):
        axis: Axis = getattr(grid, name)
        for i, want in enumerate(axis.values()):
            raw = np.zeros(4)
            raw[axis_index] = -1.0 + 2.0 * i / (axis.count - 1)
            got = getattr(discretize(raw, selection), name)
            assert got == pytest.approx(want, abs=1e-9), (name, i)


@pytest.mark.parametrize("selection", list(Selection))
def test_outputs_lie_on_the_grid_and_are_the_nearest_value(selection: Selection) -> None:
    rng = np.random.default_rng(3)
    grid = GRIDS[selection]
    for raw in rng.uniform(-1.0, 1.0, size=(500, 4)):
        cmd = discretize(raw, selection)
        for axis_index, name in enumerate(AXES):
            axis: Axis = getattr(grid, name)
            got = getattr(cmd, name)
            assert np.isclose(axis.values(), got).any(), (name, got)
            linear = axis.lo + (raw[axis_index] + 1.0) * 0.5 * (axis.hi - axis.lo)
            assert abs(got - linear) <= axis.step / 2 + 1e-9


def test_quantization_is_monotonic() -> None:
    raws = np.linspace(-1.0, 1.0, 401)
    for axis in (FINE.x_mm, FINE.z_mm, COARSE.theta_deg):
        out = [axis.quantize(r) for r in raws]
        assert all(b >= a for a, b in itertools.pairwise(out))
        assert sorted(set(out)) == pytest.approx(list(axis.values()))


@pytest.mark.parametrize("raw", [1.0001, 5.0, 1e30])
def test_clipping(raw: float) -> None:
    cmd = discretize(np.array([raw, -raw, raw, raw]), Selection.FINE)
    assert (cmd.x_mm, cmd.z_mm, cmd.theta_deg, cmd.omega) == (7.5, -3.0, 3.0, True)
    cmd = discretize(np.array([-raw, raw, -raw, -raw]), Selection.COARSE)
    assert (cmd.x_mm, cmd.z_mm, cmd.theta_deg, cmd.omega) == (-18.75, 7.5, 0.0, False)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("index", range(4))
def test_non_finite_raw_raises(bad: float, index: int) -> None:
    raw = np.zeros(4)
    raw[index] = bad
    with pytest.raises(ValueError, match="finite"):
        discretize(raw, Selection.FINE)


@pytest.mark.parametrize("raw", [np.zeros(3), np.zeros(5), np.zeros((2, 4)), []])
def test_wrong_length_raw_raises(raw: np.ndarray) -> None:
    with pytest.raises(ValueError, match="4 finite values"):
        discretize(raw, Selection.COARSE)


def test_raw_of_shape_1x4_and_lists_are_accepted() -> None:
    assert discretize(np.ones((1, 4)), Selection.FINE) == discretize([1, 1, 1, 1], Selection.FINE)


@pytest.mark.parametrize(("raw_omega", "closes"), [(-1.0, False), (-1e-6, False), (0.0, True), (0.4, True)])
def test_omega_is_the_sign_of_the_fourth_output(raw_omega: float, closes: bool) -> None:
    assert discretize(np.array([0.0, 0.0, 0.0, raw_omega]), Selection.FINE).omega is closes


def test_midpoint_raw_values() -> None:
    cmd = discretize(np.zeros(4), Selection.FINE)
    assert cmd.z_mm == 0.0  # z has an odd count: 0 is on the grid
    assert cmd.x_mm in FINE_VALUES["x_mm"] and abs(cmd.x_mm) == 2.5
    assert cmd.theta_deg in (1.0, 2.0)


def test_command_as_array() -> None:
    arr = Command(-2.5, 1.0, 3.0, True).as_array()
    assert arr.dtype == np.float32 and arr.tolist() == [-2.5, 1.0, 3.0, 1.0]
    assert Command(0.0, 0.0, 0.0, False).as_array()[3] == 0.0


@pytest.mark.parametrize(
    ("raw", "want"),
    [(0.0, Selection.FINE), (-0.0, Selection.FINE), (1e-9, Selection.FINE), (1.0, Selection.FINE),
     (-1e-9, Selection.COARSE), (-1.0, Selection.COARSE), (-0.5, Selection.COARSE)],
)  # fmt: skip
def test_select_sign_convention(raw: float, want: Selection) -> None:
    assert select(raw) is want


def test_selection_values() -> None:
    assert int(Selection.COARSE) == 0 and int(Selection.FINE) == 1


def test_aux_vectors() -> None:
    for vec, want in [
        (aux_outer(), [0.0, 0.0]),
        (aux_inner(Selection.COARSE), [0.0, 1.0]),
        (aux_inner(Selection.FINE), [1.0, 1.0]),
    ]:
        assert vec.dtype == np.float32 and vec.shape == OBS_SHAPES["aux"] and vec.tolist() == want
    a = aux_outer()
    a[0] = 5.0
    assert aux_outer()[0] == 0.0  # a fresh array each call


def test_observation_shapes_are_channel_first() -> None:
    assert OBS_SHAPES == {
        "vis": (1, 40, 40),
        "ind": (3, 25, 25),
        "thu": (3, 25, 25),
        "pro": (6,),
        "aux": (2,),
    }


def test_observation_space_contains_a_valid_sample() -> None:
    space = observation_space()
    assert set(space.spaces) == set(OBS_SHAPES)
    for key, shape in OBS_SHAPES.items():
        box = space[key]
        assert box.shape == shape and box.dtype == np.float32
        assert float(box.low.min()) == -OBS_BOUND and float(box.high.max()) == OBS_BOUND
    rng = np.random.default_rng(0)
    arrays = {k: rng.uniform(-1, 1, size=s).astype(np.float32) for k, s in OBS_SHAPES.items()}
    arrays["aux"] = aux_inner(Selection.FINE)
    obs = Observation.from_dict(arrays)
    assert space.contains(obs.as_dict())
    space.seed(1)
    assert space.contains(Observation.from_dict(space.sample()).as_dict())


def test_observation_space_rejects_out_of_bound_and_misshapen_values() -> None:
    space = observation_space()
    good = {k: np.zeros(s, np.float32) for k, s in OBS_SHAPES.items()}
    assert space.contains(good)
    assert not space.contains({**good, "pro": np.full(6, OBS_BOUND * 1.01, np.float32)})
    assert not space.contains({**good, "vis": np.zeros((40, 40, 1), np.float32)})


def test_observation_from_dict_validates() -> None:
    good = {k: np.zeros(s, np.float32) for k, s in OBS_SHAPES.items()}
    with pytest.raises(ValueError, match="shape"):
        Observation.from_dict({**good, "ind": np.zeros((25, 25, 3))})
    with pytest.raises(ValueError, match="NaN"):
        Observation.from_dict({**good, "pro": np.array([0, 0, 0, 0, 0, np.nan])})
    assert Observation.from_dict({**good, "pro": np.arange(6)}).pro.dtype == np.float32


def test_action_spaces() -> None:
    outer, inner = outer_action_space(), inner_action_space()
    assert outer.shape == (1,) and inner.shape == (4,)
    for box in (outer, inner):
        assert box.dtype == np.float32
        assert np.all(box.low == -1.0) and np.all(box.high == 1.0)


def test_action_grid_scaled() -> None:
    g = ActionGrid(Axis(-1.0, 1.0, 3), Axis(0.0, 2.0, 2), Axis(-4.0, 4.0, 5)).scaled(2.0)
    assert g == ActionGrid(Axis(-2.0, 2.0, 3), Axis(0.0, 4.0, 2), Axis(-8.0, 8.0, 5))


@pytest.mark.parametrize("selection", list(Selection))
def test_commanded_raw_is_the_cell_every_sample_in_it_maps_to(selection: Selection) -> None:
    rng = np.random.default_rng(int(selection))
    raws = rng.uniform(-1.0, 1.0, size=(4000, 4)).astype(np.float32)
    by_cell: dict[tuple[float, ...], set[tuple[float, ...]]] = {}
    for raw in raws:
        outer, cell = commanded_raw(selection, raw)
        assert select(float(outer[0])) is selection and float(outer[0]) == SELECTION_RAW[selection]
        cmd = discretize(raw, selection)
        assert discretize(cell, selection) == cmd  # the cell's raw executes the same command
        assert cell[3] == raw[3]  # omega is passed through
        by_cell.setdefault((cmd.x_mm, cmd.z_mm, cmd.theta_deg), set()).add(tuple(cell[:3].tolist()))
    g = GRIDS[selection]
    assert len(by_cell) == g.x_mm.count * g.z_mm.count * g.theta_deg.count
    assert all(len(v) == 1 for v in by_cell.values())  # every sample of a cell gives one critic input


def test_commanded_raw_of_the_grid_ends_and_centre() -> None:
    _, lo = commanded_raw(Selection.FINE, np.array([-0.99, -0.95, -0.9, 0.3], dtype=np.float32))
    np.testing.assert_allclose(lo, [-1.0, -1.0, -1.0, 0.3], atol=1e-6)
    _, mid = commanded_raw(Selection.COARSE, np.array([0.1, 0.1, -0.1, -0.5], dtype=np.float32))
    # coarse z has 7 values: raw 0.1 is the middle one; x and theta have 4: raw +-0.1 are 1/3 and -1/3
    np.testing.assert_allclose(mid, [1 / 3, 0.0, -1 / 3, -0.5], atol=1e-6)
    with pytest.raises(ValueError):
        commanded_raw(Selection.FINE, np.array([0.0, 0.0, float("nan"), 0.0]))
