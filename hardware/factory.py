"""Build a Cell from config; real drivers join as new `kind` branches, imported lazily inside them."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from hardware.arm.base import ArmConfig
from hardware.arm.factory import make_arm
from hardware.camera.base import CameraConfig
from hardware.camera.factory import make_camera
from hardware.cell import Cell
from hardware.ft.base import ForceTorqueConfig
from hardware.ft.factory import make_ft
from hardware.hand.base import HandConfig
from hardware.hand.factory import make_hand
from hardware.recycler.base import RecyclerConfig
from hardware.recycler.factory import make_recycler
from hardware.sim.world import SimConfig
from hardware.tactile.base import TactileConfig
from hardware.tactile.factory import make_tactile
from shared.config import StrictModel


class CellConfig(StrictModel):
    """One robot cell: which implementation, and each device's settings."""

    kind: Literal["sim"] = "sim"
    """Cell implementation: sim (a real cell is added later)."""
    sim: SimConfig = Field(default_factory=SimConfig)
    """Simulated world: material, stack, noise, faults (used when kind is sim)."""
    arm: ArmConfig = Field(default_factory=ArmConfig)
    """Arm driver, workspace box and home pose."""
    camera: CameraConfig = Field(default_factory=CameraConfig)
    """Wrist RGB-D camera driver and intrinsics."""
    ft: ForceTorqueConfig = Field(default_factory=ForceTorqueConfig)
    """Wrist F/T sensor driver."""
    tactile: TactileConfig = Field(default_factory=TactileConfig)
    """Fingertip tactile sensor driver (both fingers)."""
    hand: HandConfig = Field(default_factory=HandConfig)
    """Pneumatic valve driver."""
    recycler: RecyclerConfig = Field(default_factory=RecyclerConfig)
    """Stack recycling mechanism driver."""
    hand_eye: tuple[tuple[float, float, float, float], ...] | None = None
    """4x4 camera -> world calibration, row-major; None uses the sim camera's own placement."""


def build_cell(cfg: CellConfig, cell_id: str) -> Cell:
    """All devices of one cell; in a sim cell they share one SimWorld seeded from cfg.sim.seed and cell_id."""
    if cfg.kind == "sim":
        from hardware.sim.world import SimWorld

        world = SimWorld(
            cfg.sim, f"{cell_id}-{cfg.sim.material}"[:32], cfg.camera.intrinsics(), cfg.arm.home_pose()
        )
        hand_eye = world.hand_eye() if cfg.hand_eye is None else np.array(cfg.hand_eye, dtype=np.float64)
        if hand_eye.shape != (4, 4):
            raise ValueError(f"hand_eye must be 4x4, got {hand_eye.shape}")
        return Cell(
            cell_id=cell_id,
            arm=make_arm(cfg.arm, world),
            camera=make_camera(cfg.camera, world),
            ft=make_ft(cfg.ft, world),
            tactile_index=make_tactile(cfg.tactile, world, "index"),
            tactile_thumb=make_tactile(cfg.tactile, world, "thumb"),
            hand=make_hand(cfg.hand, world),
            recycler=make_recycler(cfg.recycler, world),
            hand_eye=hand_eye,
            scene_source=world,
        )
    raise ValueError(f"unknown cell kind {cfg.kind!r}")
