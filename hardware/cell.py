"""The robot cell: every device of one workstation, with a safety exit that always relaxes the hand.

One trial, exactly as the actor runs it (this sequence is exercised by tests/hardware/test_hw_cell.py)::

    with build_cell(cfg, "cell0") as cell:
        frame = cell.camera.capture()
        u, v = ...                                     # slip pixel in the stack's upper-right corner region
        p_cam = frame.intrinsics.deproject(u, v, float(frame.depth[v, u]))
        p_w = cell.camera_to_world(p_cam)              # = (hand_eye @ [p_cam, 1])[:3]
        slip = cell.arm.move_to(Pose.at(p_w + [0, 0, 0.003], yaw_deg=slip_yaw))  # 3 mm standoff
        cell.hand.inflate("index")                     # the index slips onto the top layer
        ind, thu, ft = cell.tactile_index.read(), cell.tactile_thumb.read(), cell.ft.read()
        cell.hand.deflate("index")
        cell.arm.move_relative(x_mm, z_mm, theta_deg)  # policy action in H (z > 0 presses down)
        cell.hand.inflate("both")                      # grasp
        cell.arm.move_relative(0.0, -50.0, 0.0)        # lift 50 mm
        after = cell.camera.capture()                  # shows the next page number if one layer came up
        held = cell.reported_layers()                  # sim only; None on a real cell
        cell.hand.deflate("both")                      # lifted layers are put aside
        cell.arm.home()
        if cell.scene().layer_index >= cell.scene().stack_layers:
            cell.recycler.reset()

slip_yaw is the slip direction: alpha points from the index to the thumb, across the edge to be lifted
(yaw 0 = +x, towards the stack's right edge). Frames are documented in hardware.arm.base.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from types import TracebackType

import numpy as np

from hardware.arm.base import Arm
from hardware.camera.base import Camera
from hardware.ft.base import ForceTorque
from hardware.hand.base import Hand
from hardware.recycler.base import Recycler
from hardware.scene import SceneInfo, SceneSource
from hardware.tactile.base import Tactile

log = logging.getLogger(__name__)


@dataclass
class Cell:
    """Devices of one cell; hand_eye is the 4x4 camera -> world transform."""

    cell_id: str
    arm: Arm
    camera: Camera
    ft: ForceTorque
    tactile_index: Tactile
    tactile_thumb: Tactile
    hand: Hand
    recycler: Recycler
    hand_eye: np.ndarray
    scene_source: SceneSource

    def scene(self) -> SceneInfo:
        return self.scene_source.scene()

    def reported_layers(self) -> int | None:
        """Layers in the hand now; only a simulated cell knows (a real one returns None)."""
        return self.scene_source.reported_layers()

    def camera_to_world(self, point_cam: np.ndarray) -> np.ndarray:
        """A camera-frame point (e.g. from Intrinsics.deproject) in the world frame."""
        return (self.hand_eye @ np.append(np.asarray(point_cam, dtype=np.float64), 1.0))[:3]

    def safe_stop(self) -> list[BaseException]:
        """Deflate both fingers and stop the arm, each tried even if the other fails; returns the errors."""
        errors: list[BaseException] = []
        for step in (lambda: self.hand.deflate("both"), self.arm.stop):
            try:
                step()
            except Exception as exc:  # safety path: keep going, report below
                log.exception("safe_stop step failed")
                errors.append(exc)
        return errors

    def close(self) -> list[BaseException]:
        """safe_stop, then close every device; returns every error met."""
        errors = self.safe_stop()
        devices = (
            self.camera,
            self.ft,
            self.tactile_index,
            self.tactile_thumb,
            self.recycler,
            self.hand,
            self.arm,
        )
        for dev in devices:
            try:
                dev.close()
            except Exception as exc:
                log.exception("closing %s failed", type(dev).__name__)
                errors.append(exc)
        return errors

    def __enter__(self) -> Cell:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        errors = self.close()
        if exc is None and errors:
            raise errors[0]
