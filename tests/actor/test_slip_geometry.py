"""Rotations, warps and crop windows of the slip network's inputs."""

from __future__ import annotations

import numpy as np
import pytest

from actor.slip.geometry import (
    DIRECTIONS_DEG,
    NET_H,
    NET_W,
    OUT_OF_VIEW,
    angle_diff_deg,
    make_warp,
    nearest_rotation,
    object_window,
    outline_points,
    warp_mask,
)
from actor.slip.network import STRIDE


def test_twelve_rotations_every_15_degrees_over_minus90_to_75() -> None:
    assert len(DIRECTIONS_DEG) == 12
    assert DIRECTIONS_DEG[0] == -90.0 and DIRECTIONS_DEG[-1] == 75.0
    assert np.allclose(np.diff(DIRECTIONS_DEG), 15.0)
    assert nearest_rotation(1.0) == DIRECTIONS_DEG.index(0.0)
    assert nearest_rotation(-44.0) == DIRECTIONS_DEG.index(-45.0)
    assert angle_diff_deg(170.0, -170.0) == pytest.approx(20.0)


@pytest.mark.parametrize("direction", DIRECTIONS_DEG)
def test_warp_brings_the_slip_direction_to_plus_u_and_inverts(direction: float) -> None:
    wp = make_warp(direction, 640, 480)
    p = np.array([[400.0, 130.0]])
    a = np.deg2rad(direction)
    q = p + 20.0 * np.array([[np.cos(a), -np.sin(a)]])  # 20 px along the direction in the image (v down)
    pn, qn = wp.to_net(p)[0], wp.to_net(q)[0]
    d = qn - pn
    assert d[0] > 0 and abs(d[1]) < 1e-6 * 20 + 1e-9  # along +u only
    assert np.allclose(wp.to_image(wp.to_net(p)), p)


def test_every_rotation_of_the_frame_fits_the_network_input() -> None:
    corners = np.array([[0, 0], [639, 0], [639, 479], [0, 479]], dtype=float)
    for d in DIRECTIONS_DEG:
        c = make_warp(d, 640, 480).to_net(corners)
        assert c.min() >= -0.5 and c[:, 0].max() <= NET_W - 0.5 and c[:, 1].max() <= NET_H - 0.5


def test_cropped_warp_equals_the_crop_of_the_full_warp() -> None:
    mask = np.zeros((480, 640), bool)
    mask[100:300, 250:500] = True
    wp = make_warp(-30.0, 640, 480)
    win = object_window(wp.to_net(outline_points(mask)), 32)
    x0, y0, w, h = win
    assert x0 % STRIDE == 0 and y0 % STRIDE == 0 and w % STRIDE == 0 and h % STRIDE == 0
    full = warp_mask(mask, wp)
    crop = warp_mask(mask, wp, win)
    assert np.allclose(full[y0 : y0 + h, x0 : x0 + w], crop, atol=1e-5)
    obj_full, obj_crop = np.clip(full, 0, None).sum(), np.clip(crop, 0, None).sum()
    assert obj_full == pytest.approx(obj_crop, rel=1e-4)  # nothing of the object is cut off


def test_outside_the_camera_frame_is_marked() -> None:
    mask = np.zeros((480, 640), bool)
    mask[200:280, 300:340] = True
    for d in (-90.0, -45.0, 0.0, 30.0):
        wp = make_warp(d, 640, 480)
        x = warp_mask(mask, wp)
        centre = wp.to_net(np.array([[320.0, 100.0]]))[0].round().astype(int)  # in frame, off the object
        assert x[centre[1], centre[0]] == 0.0
        assert x[0, 0] == OUT_OF_VIEW and x[NET_H - 1, NET_W - 1] == OUT_OF_VIEW  # canvas corners
        assert x.max() == pytest.approx(1.0)
