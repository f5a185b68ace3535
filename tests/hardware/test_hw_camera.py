"""Camera contract: frame shapes and dtypes, intrinsics consistency, pixel -> world through hand_eye."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from hardware.camera.base import Camera, Intrinsics
from hardware.cell import Cell
from hardware.errors import SensorTimeout
from hardware.sim.world import SimWorld

MakeCell = Callable[..., Cell]


def test_frame_shapes(cell: Cell) -> None:
    assert isinstance(cell.camera, Camera)
    f1, f2 = cell.camera.capture(), cell.camera.capture()
    assert f1.color.shape == (480, 640, 3) and f1.color.dtype == np.uint8
    assert f1.depth.shape == (480, 640) and f1.depth.dtype == np.float32
    assert np.isfinite(f1.depth).all() and (f1.depth > 0).all()
    assert f2.timestamp > f1.timestamp
    assert f1.intrinsics == cell.camera.intrinsics
    assert not np.array_equal(f1.depth, f2.depth)  # every frame has fresh noise


def test_project_deproject_round_trip() -> None:
    intr = Intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)
    rng = np.random.default_rng(0)
    for _ in range(20):
        u, v, d = rng.uniform(0, 640), rng.uniform(0, 480), rng.uniform(0.2, 1.0)
        assert np.allclose(intr.project(intr.deproject(u, v, d)), (u, v))
    with pytest.raises(ValueError):
        intr.project(np.array([0.0, 0.0, -1.0]))


@pytest.mark.parametrize("material", ["printer_paper", "winter_fabric"])
def test_corner_pixel_to_world(make_cell: MakeCell, truth: Callable[[Cell], SimWorld], material: str) -> None:
    cell = make_cell(material=material, stack_yaw_deg=8.0)
    w = truth(cell)
    for _ in range(5):
        frame = cell.camera.capture()
        inside = w.stack_to_world(-10.0, -10.0)  # 10 mm inside the corner along both edges
        top = w.top_mm() / 1000.0
        u, v = (round(c) for c in w.project_world(np.array([*inside, top])))
        d = float(np.median(frame.depth[v - 2 : v + 3, u - 2 : u + 3]))
        p_w = cell.camera_to_world(frame.intrinsics.deproject(u, v, d))
        assert np.linalg.norm(p_w[:2] - inside) < 0.002
        assert abs(p_w[2] - float(w.surface_mm_at(inside)) / 1000.0) < 0.004
        outside = w.stack_to_world(15.0, 15.0)
        uo, vo = (round(c) for c in w.project_world(np.array([*outside, 0.0])))
        assert frame.depth[vo, uo] > d + 0.5 * top  # the support plane lies deeper
        assert frame.color[v, u].mean() > frame.color[vo, uo].mean() + 40  # stacks are brighter
        w._new_episode()


def test_timeout_knob(make_cell: MakeCell) -> None:
    with pytest.raises(SensorTimeout):
        make_cell(camera_timeout_prob=1.0).camera.capture()
