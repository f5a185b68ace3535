"""Observation and action spaces of the paper (S5, Table S4) and the inner loop's discretization."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import gymnasium as gym
import numpy as np

#: Observation keys and shapes, channel first so that the CNN encoders take them as they are.
OBS_SHAPES: dict[str, tuple[int, ...]] = {
    "vis": (1, 40, 40),  # depth crop around the slip point, metres relative to the crop's median
    "ind": (3, 25, 25),  # index fingertip deformation field (alpha, beta, gamma)
    "thu": (3, 25, 25),  # thumb fingertip deformation field
    "pro": (6,),  # F/T in the fingertip frame: f_alpha, f_beta, f_gamma, m_alpha, m_beta, m_gamma
    "aux": (2,),  # (action-space selection, loop flag): outer (0, 0), inner (selection, 1)
}
OBS_DTYPE = np.float32
#: Bound of every observation entry after the actor's normalisation; SB3 needs a finite Box.
OBS_BOUND = 100.0


class Selection(IntEnum):
    """The outer loop's choice of action-space granularity."""

    COARSE = 0
    FINE = 1


def observation_space() -> gym.spaces.Dict:
    """The multisensory observation space shared by the outer and inner loops."""
    return gym.spaces.Dict(
        {k: gym.spaces.Box(-OBS_BOUND, OBS_BOUND, shape=s, dtype=OBS_DTYPE) for k, s in OBS_SHAPES.items()}
    )


def outer_action_space() -> gym.spaces.Box:
    """One continuous output; its sign selects coarse (< 0) or fine (>= 0)."""
    return gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def inner_action_space() -> gym.spaces.Box:
    """(x, z, theta, Omega) in [-1, 1], rescaled into the selected space."""
    return gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)


def select(raw_outer: float) -> Selection:
    """Map the outer policy's output to a granularity."""
    return Selection.FINE if raw_outer >= 0.0 else Selection.COARSE


def aux_outer() -> np.ndarray:
    """Aux for the outer loop: selection placeholder 0, flag 0."""
    return np.zeros(2, dtype=OBS_DTYPE)


def aux_inner(selection: Selection) -> np.ndarray:
    """Aux for the inner loop: the selection made, flag 1."""
    return np.array([float(selection), 1.0], dtype=OBS_DTYPE)


@dataclass(frozen=True)
class Axis:
    """A discretized axis: ``count`` evenly spaced values from ``lo`` to ``hi``."""

    lo: float
    hi: float
    count: int

    @property
    def step(self) -> float:
        return (self.hi - self.lo) / (self.count - 1)

    def values(self) -> np.ndarray:
        return np.linspace(self.lo, self.hi, self.count)

    def raw_of(self, value: float) -> float:
        """The raw output in [-1, 1] that rescales exactly onto ``value`` (the inverse of the rescaling)."""
        return float(np.clip(-1.0 + 2.0 * (value - self.lo) / (self.hi - self.lo), -1.0, 1.0))

    def quantize(self, raw: float) -> float:
        """Rescale raw in [-1, 1] onto [lo, hi] and snap to the nearest grid value."""
        r = float(np.clip(raw, -1.0, 1.0))
        v = self.lo + (r + 1.0) * 0.5 * (self.hi - self.lo)
        idx = int(np.clip(round((v - self.lo) / self.step), 0, self.count - 1))
        return float(self.lo + idx * self.step)


@dataclass(frozen=True)
class ActionGrid:
    """One granularity: x along alpha (mm), z along gamma (mm), theta about beta (degrees)."""

    x_mm: Axis
    z_mm: Axis
    theta_deg: Axis

    def scaled(self, factor: float) -> ActionGrid:
        return ActionGrid(
            Axis(self.x_mm.lo * factor, self.x_mm.hi * factor, self.x_mm.count),
            Axis(self.z_mm.lo * factor, self.z_mm.hi * factor, self.z_mm.count),
            Axis(self.theta_deg.lo * factor, self.theta_deg.hi * factor, self.theta_deg.count),
        )


#: S5 fine space: z -3..3 mm step 1, x -7.5..7.5 mm step 5, theta 0..3 degrees step 1.
FINE = ActionGrid(Axis(-7.5, 7.5, 4), Axis(-3.0, 3.0, 7), Axis(0.0, 3.0, 4))
#: S5 coarse space: ranges 2.5 times the fine ones with the same number of values.
COARSE = FINE.scaled(2.5)
GRIDS = {Selection.COARSE: COARSE, Selection.FINE: FINE}


@dataclass(frozen=True)
class Command:
    """A gripper displacement relative to the post-slip pose, and whether the hand closes."""

    x_mm: float
    z_mm: float
    theta_deg: float
    omega: bool

    def as_array(self) -> np.ndarray:
        return np.array([self.x_mm, self.z_mm, self.theta_deg, float(self.omega)], dtype=np.float32)


def discretize(raw_inner: np.ndarray, selection: Selection) -> Command:
    """Rescale the inner policy's raw output into the selected grid (S5).

    Omega is the policy's close flag (raw >= 0); the episode has length one, so the hand closes at its end
    whatever it says (paper S5) and the executed command always has omega true.
    """
    raw = np.asarray(raw_inner, dtype=np.float64).reshape(-1)
    if raw.shape != (4,) or not np.isfinite(raw).all():
        raise ValueError(f"inner action must be 4 finite values, got {raw_inner!r}")
    g = GRIDS[selection]
    return Command(
        g.x_mm.quantize(raw[0]), g.z_mm.quantize(raw[1]), g.theta_deg.quantize(raw[2]), bool(raw[3] >= 0)
    )


#: Raw outer output the critics see for each selection: the middle of its half of [-1, 1].
SELECTION_RAW = {Selection.COARSE: -0.5, Selection.FINE: 0.5}


def commanded_raw(selection: Selection | int, raw_inner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The raw actions of the grid cell that was executed: what the learner's critics are trained on.

    The reward depends on the raw outputs only through select() and discretize(); a critic fed the sampled
    raw values must learn that staircase from a few samples per cell and blurs each cell into its neighbours
    (z cells are 1 mm on a success window about 2 mm wide). Fed the cell it learns the table itself, and
    the actors still read it at their continuous outputs. Omega stays as sampled (it changes nothing).
    """
    sel = Selection(int(selection))
    cmd = discretize(raw_inner, sel)
    g = GRIDS[sel]
    cell = np.array(
        [
            g.x_mm.raw_of(cmd.x_mm),
            g.z_mm.raw_of(cmd.z_mm),
            g.theta_deg.raw_of(cmd.theta_deg),
            float(np.asarray(raw_inner, dtype=np.float64).reshape(-1)[3]),
        ],
        dtype=np.float32,
    )
    return np.array([SELECTION_RAW[sel]], dtype=np.float32), cell
