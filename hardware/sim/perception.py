"""How the simulated cell sees for fast trials: its fast camera and a slip planner that reads the ground truth.

A trial (hardware.trial) takes its perception as a parameter. On a simulated cell the benchmarks want
thousands of trials without rendering a 640x480 frame and running the slip network on it, so:

* :class:`SimFastPerception` renders only the depth window around the slip pixel (with the full frame's noise
  model) and takes the slip pixel 12 px inside the top layer's upper-right corner along the diagonal, the
  classical stand-in for the slip network; it slips along +x (yaw 0);
* :func:`corner_planner` is the same planner for a rendered full frame (``CameraPerception``), so a caller that
  wants the after-image (the reward readers' benchmark) gets it without the slip network.

Both read the slip height from the 5x5 median depth at the slip pixel; ``height`` replaces it with the
stack's pre-measured profile (the position-based protocol) or the true surface (the sim report's probes).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hardware.camera.base import RGBDFrame
from hardware.cell import Cell
from hardware.sim.world import SimWorld
from hardware.trial import Look, Planner

SLIP_INSET_PX = 12
"""The slip pixel's inset from the seen corner along the diagonal (about 8 mm at 0.4 m)."""
PLAN_WINDOW_HALF_PX = 2
"""Half-side of the depth window the ground-truth planner reads the slip point from (5 x 5 pixels)."""
FRAME_S = 1 / 30
"""Sim time one capture takes (the L515's 30 fps)."""

HeightSource = Literal["depth", "pre_measured", "true"]
PixelFn = Callable[[SimWorld], tuple[int, int]]


def corner_pixel(world: SimWorld) -> tuple[int, int]:
    """The top layer's pixel that maximises u - v (what a colour segmentation's mask gives), integer."""
    top_m = world.top_mm() / 1000.0
    w, h = world.size_mm
    best: tuple[float, float] | None = None
    for xs, ys in ((0.0, 0.0), (-w, 0.0), (-w, -h), (0.0, -h)):
        xy = world.stack_to_world(xs, ys)
        u, v = world.project_world(np.array([xy[0], xy[1], top_m]))
        if best is None or u - v > best[0] - best[1]:
            best = (u, v)
    assert best is not None
    return math.floor(best[0]), math.ceil(best[1])


def slip_pixel(world: SimWorld) -> tuple[int, int]:
    """The corner pixel moved SLIP_INSET_PX inwards along the diagonal, inside the image."""
    cu, cv = corner_pixel(world)
    intr = world.intrinsics
    u = int(np.clip(cu - SLIP_INSET_PX, 0, intr.width - 1))
    v = int(np.clip(cv + SLIP_INSET_PX, 0, intr.height - 1))
    return u, v


def depth_window(world: SimWorld, u: int, v: int, size: int) -> np.ndarray:
    """The size x size depth (metres) centred on (u, v), edge-padded like hardware.trial.window."""
    intr = world.intrinsics
    half = size // 2
    u0, v0 = max(u - half, 0), max(v - half, 0)
    u1, v1 = min(u - half + size, intr.width), min(v - half + size, intr.height)
    win = world.render_depth_window(u0, v0, u1 - u0, v1 - v0)
    pad = ((v0 - (v - half), (v - half + size) - v1), (u0 - (u - half), (u - half + size) - u1))
    return np.pad(win, pad, mode="edge") if any(p for pp in pad for p in pp) else win


def point_from_window(world: SimWorld, u: int, v: int, window_m: np.ndarray) -> np.ndarray:
    """5x5 median depth at the window's centre, deprojected and taken to the world through hand_eye."""
    half = window_m.shape[0] // 2
    patch = window_m[max(half - 2, 0) : half + 3, max(half - 2, 0) : half + 3]
    valid = patch[np.isfinite(patch) & (patch > 0)]
    if valid.size == 0:
        raise ValueError(f"no valid depth around the slip pixel ({u}, {v})")
    p_cam = world.intrinsics.deproject(u, v, float(np.median(valid)))
    return (world.hand_eye() @ np.append(p_cam, 1.0))[:3]


def with_height(world: SimWorld, point: np.ndarray, height: HeightSource) -> np.ndarray:
    """The slip point with its height from the chosen source."""
    p = np.asarray(point, dtype=np.float64).copy()
    if height == "pre_measured":
        p[2] = world.pre_measured_mm() / 1000.0
    elif height == "true":
        p[2] = float(world.surface_mm_at(p[:2])) / 1000.0
    return p


@dataclass
class SimFastPerception:
    """The simulated camera without full frames; ``pixel`` picks the slip pixel (default: slip_pixel)."""

    world: SimWorld
    height: HeightSource = "depth"
    pixel: PixelFn = slip_pixel

    def look(self, cell: Cell, window_px: int) -> Look:
        w = self.world
        w.check_camera()
        u, v = self.pixel(w)
        if self.height == "depth":
            win = depth_window(w, u, v, window_px)
            point = point_from_window(w, u, v, win)
        else:  # the pixel still comes from the camera; the height from elsewhere
            win = np.full((window_px, window_px), w.cfg.camera_height_m - w.top_mm() / 1000.0)
            p_cam = w.intrinsics.deproject(u, v, float(win[0, 0]))
            point = (w.hand_eye() @ np.append(p_cam, 1.0))[:3]
        w.advance(FRAME_S)
        return Look(u, v, 0.0, 1.0, with_height(w, point, self.height), win, None)

    def after(self, cell: Cell) -> RGBDFrame | None:
        return None


def corner_planner(world: SimWorld, height: HeightSource = "depth") -> Planner:
    """A slip planner for full frames that reads the slip pixel from the sim's ground truth."""

    @dataclass(frozen=True)
    class _Slip:
        u: int
        v: int
        direction_deg: float
        affordance: float
        point_world: np.ndarray

    def plan(frame: RGBDFrame, _hand_eye: np.ndarray) -> _Slip:
        u, v = slip_pixel(world)
        half = PLAN_WINDOW_HALF_PX
        pad = np.pad(frame.depth, half, mode="edge")
        point = point_from_window(world, u, v, pad[v : v + 2 * half + 1, u : u + 2 * half + 1])
        return _Slip(u, v, 0.0, 1.0, with_height(world, point, height))

    return plan


__all__ = [
    "SLIP_INSET_PX",
    "HeightSource",
    "SimFastPerception",
    "corner_pixel",
    "corner_planner",
    "depth_window",
    "point_from_window",
    "slip_pixel",
    "with_height",
]
