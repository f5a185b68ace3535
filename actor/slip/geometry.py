"""From the camera image to the slip network's rotated inputs and back.

Each network input is the mask padded to a canvas on which every rotation of the camera frame fits (its side
is the frame's diagonal), rotated about the canvas centre, and resized to 640x480: one similarity transform
per rotation, applied with a single ``cv2.warpAffine``. Rotation k brings slip direction ``DIRECTIONS_DEG[k]``
to the image's +u axis; the network scores "slip along +u from this pixel".

Directions: 12 rotations every 15 degrees over the half-open range [-90, 75] (-90 = down in the image, 0 =
+u = world +x, 75 = up and right). A slip can therefore point anywhere with a component towards +u, or
straight down; the preference rules of data.py are chosen inside this range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from actor.slip.network import STRIDE

DIRECTIONS_DEG: tuple[float, ...] = tuple(float(-90 + 15 * k) for k in range(12))
NET_W, NET_H = 640, 480
ROTATION_CODE: tuple[float, ...] = tuple(1.0 - 0.75 * k / 11 for k in range(12))
"""Scale of rotation k's input (1.0 at -90 down to 0.25 at 75): object pixels carry it, background stays 0.

A mask alone cannot say which rotation it is: a disc looks the same in all 12, a square in those 90 degrees
apart, a portrait book rotated by 90 like a landscape one, so the network could not prefer one world
direction. Coding the rotation in the mask's value keeps the input 640x480x1 and the background 0 (so crops
still equal the full frame) and lets a slip preference name a direction.
"""
OUT_OF_VIEW = -1.0
"""Value of the canvas outside the camera frame (before the rotation code scales it).

An object cut by the image border would otherwise end in an edge (or a corner) that looks like its own;
marking what the camera did not see tells the network which edges are the frame's, and the frame's rotated
border also shows the rotation.
"""


def angle_diff_deg(a: float, b: float) -> float:
    """Smallest absolute difference of two directions, degrees in [0, 180]."""
    return abs((a - b + 180.0) % 360.0 - 180.0)


def nearest_rotation(direction_deg: float) -> int:
    """Index of the rotation whose slip direction is closest to ``direction_deg``."""
    return int(np.argmin([angle_diff_deg(direction_deg, d) for d in DIRECTIONS_DEG]))


@dataclass(frozen=True)
class Warp:
    """The similarity ``p_net = scale * R(-direction) (p_img - c_img) + c_net`` of one rotation."""

    direction_deg: float
    matrix: np.ndarray  # (2, 3) image -> network input
    inverse: np.ndarray  # (2, 3) network input -> image

    def to_net(self, pts: np.ndarray) -> np.ndarray:
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        return p @ self.matrix[:, :2].T + self.matrix[:, 2]

    def to_image(self, pts: np.ndarray) -> np.ndarray:
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        return p @ self.inverse[:, :2].T + self.inverse[:, 2]


def canvas_scale(width: int, height: int) -> float:
    """Network pixels per image pixel: the frame's diagonal fits the network input's shorter side."""
    return min(NET_W, NET_H) / math.hypot(width, height)


def make_warp(direction_deg: float, width: int, height: int, scale: float | None = None) -> Warp:
    s = canvas_scale(width, height) if scale is None else scale
    a = math.radians(-direction_deg)  # rotating the image by -d brings direction d to +u
    # a rotation by a, counter-clockwise as seen in the image (v down): (cos t, -sin t) -> (cos(t+a), -sin(t+a))
    r = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    c_img = np.array([(width - 1) / 2.0, (height - 1) / 2.0])
    c_net = np.array([(NET_W - 1) / 2.0, (NET_H - 1) / 2.0])
    m = np.zeros((2, 3))
    m[:, :2] = s * r
    m[:, 2] = c_net - s * r @ c_img
    inv = np.zeros((2, 3))
    inv[:, :2] = r.T / s
    inv[:, 2] = c_img - r.T @ c_net / s
    return Warp(direction_deg, m, inv)


def warps(width: int, height: int) -> list[Warp]:
    return [make_warp(d, width, height) for d in DIRECTIONS_DEG]


def warp_mask(mask: np.ndarray, warp: Warp, window: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """The mask (H, W) in the network input, float32: 1 on the object, 0 on the background, OUT_OF_VIEW
    outside the camera frame; ``window`` (x0, y0, w, h) crops it.

    Cropping here equals cropping the full 640x480 warp (the window shifts the transform), at the window's
    cost only.
    """
    x0, y0, w, h = (0, 0, NET_W, NET_H) if window is None else window
    m = warp.matrix.copy()
    m[:, 2] -= (x0, y0)
    src = mask.astype(np.float32)
    return cv2.warpAffine(
        src, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=OUT_OF_VIEW
    )


def object_window(mask_pts_net: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    """Window (x0, y0, w, h) on the network input around the object's points plus ``margin``, on the
    stride grid so that the cropped features coincide with the full frame's; clipped to the input."""
    lo = np.floor((mask_pts_net.min(axis=0) - margin) / STRIDE).astype(int) * STRIDE
    hi = np.ceil((mask_pts_net.max(axis=0) + margin + 1) / STRIDE).astype(int) * STRIDE
    x0, y0 = max(0, int(lo[0])), max(0, int(lo[1]))
    x1, y1 = min(NET_W, int(hi[0])), min(NET_H, int(hi[1]))
    if x1 - x0 < STRIDE or y1 - y0 < STRIDE:
        raise ValueError("object window is empty")
    return x0, y0, x1 - x0, y1 - y0


def outline_points(mask: np.ndarray) -> np.ndarray:
    """The convex hull of the mask, (N, 2) image pixels (u, v): enough to bound it under any similarity."""
    pts = cv2.findNonZero(mask.astype(np.uint8))
    if pts is None:
        raise ValueError("empty mask")
    return cv2.convexHull(pts).reshape(-1, 2).astype(np.float64)


def unwarp_map(prob: np.ndarray, warp: Warp, width: int, height: int) -> np.ndarray:
    """A full network-input map (NET_H, NET_W) back in the camera image (height, width)."""
    return cv2.warpAffine(
        prob.astype(np.float32), warp.inverse, (width, height), flags=cv2.INTER_LINEAR, borderValue=0.0
    )
