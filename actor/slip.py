"""Where to slip: a classical stand-in for the slip network (segment by colour, take the mask's corner).

It finds the stack's upper-right corner in the image, steps inward along the diagonal and slips towards the
right edge (+u), reporting the slip point in pixels and in the world frame. The learned affordance network replaces ``plan_slip`` later.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hardware.camera.base import RGBDFrame


class SlipError(RuntimeError):
    """No object found where a slip could start."""


@dataclass(frozen=True)
class Slip:
    u: int
    v: int
    direction_deg: float  # slip direction = hand yaw: 0 = image +u = world +x, counter-clockwise
    point_world: np.ndarray  # (3,) metres
    affordance: float
    mask: np.ndarray  # (H, W) bool


def segment(frame: RGBDFrame) -> np.ndarray:
    """Largest bright region (Otsu on grey): the stack on a darker support plane."""
    grey = cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY)
    _, th = cv2.threshold(grey, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(th, connectivity=8)
    if n <= 1:
        raise SlipError("no object in view")
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[largest, cv2.CC_STAT_AREA] < 500:
        raise SlipError("object in view is too small to slip on")
    return np.asarray(labels == largest)


def plan_slip(frame: RGBDFrame, hand_eye: np.ndarray, inset_px: int = 12) -> Slip:
    """Slip at the upper-right corner of the mask, ``inset_px`` inside it along the diagonal."""
    mask = segment(frame)
    vs, us = np.nonzero(mask)
    score = us.astype(np.int64) - vs.astype(np.int64)
    i = int(np.argmax(score))
    cu, cv = int(us[i]), int(vs[i])
    u = int(np.clip(cu - inset_px, 0, mask.shape[1] - 1))
    v = int(np.clip(cv + inset_px, 0, mask.shape[0] - 1))
    patch = frame.depth[max(v - 2, 0) : v + 3, max(u - 2, 0) : u + 3]
    valid = patch[np.isfinite(patch) & (patch > 0)]
    if valid.size == 0:
        raise SlipError(f"no valid depth at slip pixel ({u}, {v})")
    depth = float(np.median(valid))
    p_cam = frame.intrinsics.deproject(u, v, depth)
    p_world = (hand_eye @ np.append(p_cam, 1.0))[:3]
    return Slip(u, v, 0.0, p_world, 1.0, mask)


def depth_crop(frame: RGBDFrame, u: int, v: int, size: int = 40) -> np.ndarray:
    """A size x size depth crop centred on (u, v), in mm relative to the depth at the centre (1, size, size)."""
    h, w = frame.depth.shape
    half = size // 2
    pad = np.pad(frame.depth, half, mode="edge")
    crop = pad[v : v + size, u : u + size].astype(np.float64)
    centre = crop[half, half]
    if not np.isfinite(centre) or centre <= 0:
        raise SlipError(f"no valid depth at ({u}, {v})")
    rel = np.where(np.isfinite(crop), (crop - centre) * 1000.0, 0.0)
    assert rel.shape == (size, size), (h, w)
    return rel[None, ...].astype(np.float32)
