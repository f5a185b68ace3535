"""What the simulated senses carry, independent of any learning run (``ltdom sim validate``'s first two sections).

Sensed trials run through the cell's one trial sequence (hardware.trial via hardware.sim.trials.SimTrials) with a
scripted policy that, at the decision point, records the observation, the hidden state and every grid action's
success probability, and grasps with the oracle's action (the states a good policy meets).

* identifiability: a hidden variable is decisive when moving it by one standard deviation (of its values over
  the collected states) moves the oracle's best grid cell by one step or more in at least ``DECISIVE_SHARE`` of
  the states; a decisive variable must be predictable, leave-one-material-out, from the channel that physically
  carries it (R^2 >= ``R2_MIN``). Every variable is reported with its R^2 from every channel and from touch and
  F/T together (``touch+ft``), the channel of the stack's compliance (docs/decisions/0019-compliance-from-the-
  pad-and-the-body.md).
* complementarity: held-out R^2 of every action's success probability from depth alone, depth + touch, depth + F/T
  and all three; touch and F/T must each add at least ``GAIN_MIN`` beyond the other and depth.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from hardware.arm.base import Pose
from hardware.sim import physics as ph
from hardware.sim.trials import Action, ScriptedPolicy, SimTrials
from hardware.sim.world import SimConfig, SimWorld
from ltdom.benchmarks.sim_report import (
    _depth_features,
    _standardise,
    _touch_features,
    grid_actions,
    ridge_fit_predict,
)
from ltdom.benchmarks.sim_validate import entry
from shared.spaces import COARSE, FINE, Selection

MATERIALS = ("book", "winter_fabric", "coated_paper", "plastic_paper", "summer_fabric", "towel", "tshirt")
"""The objects whose slips the checks pool: the training objects and the unseen ones."""
HIDDEN: dict[str, str] = {
    "contact_depth_mm": "ft",
    "finger_friction": "touch",
    "under_friction": "touch",
    "next_friction": "touch",
    "bending_n_mm": "touch",
    "compliance_mm_n": "touch+ft",
}
"""Hidden variables and the channel that physically carries each during the slip: the F/T feels how deep the
finger presses, touch the fingertip's friction, the drag of the top layer over the next and its flap's
resistance; nothing in the slip touches the interface below the second layer. The stack's compliance is the
pair's: the F/T reads the whole normal load, the pad's and the finger body's (which meets the stack only as far
as the pad sinks into it), touch the pad's load and patch alone, so the body's share, the stack's sinking, is
their difference (docs/decisions/0019-compliance-from-the-pad-and-the-body.md)."""
JOINT = ("touch", "ft")
"""The channels read together as ``touch+ft``."""
STATE_FIELDS = ("finger_friction", "under_friction", "next_friction", "bending_n_mm", "compliance_mm_n")
SECOND_LAYER_FIELDS = frozenset({"next_friction"})
"""Variables of the interface below a second layer: undefined (NaN, left out of their figures) when the top
layer is the last one, where the world's state holds a sentinel for "nothing below can move" (10.0), not a
friction a sense could carry."""
DECISIVE_SHARE = 0.2
"""Share of states in which a one-std change must move the best cell for the variable to count as decisive."""
R2_MIN = 0.5
"""Least leave-one-material-out R^2 of a decisive variable from its channel."""
GAIN_MIN = 0.02
"""Least R^2 a sense must add beyond the other sense and depth."""
_ACTIONS = grid_actions()
_STEPS = np.concatenate(
    [
        np.tile(
            [g.x_mm.step, g.z_mm.step, g.theta_deg.step], (g.x_mm.count * g.z_mm.count * g.theta_deg.count, 1)
        )
        for g in (FINE, COARSE)
    ]
)
"""Each grid action's step sizes (x mm, z mm, theta deg), in the order of grid_actions()."""


@dataclasses.dataclass
class Slips:
    """Per trial: channel features, hidden variables, every action's success and the perturbed best cells."""

    features: dict[str, list[np.ndarray]]
    hidden: dict[str, list[float]]
    p_one: list[np.ndarray]
    states: list[tuple[ph.TopState, ph.GraspGeometry, ph.GraspGeometry]]
    material: list[str]


def _record(slips: Slips, obj: str) -> Callable[[SimWorld, Pose], tuple[Selection | None, Action]]:
    def choose(world: SimWorld, pose: Pose) -> tuple[Selection | None, Action]:
        st = world.top_state()
        a = _ACTIONS
        geo = world.grasp_geometry(pose, a[:, 0], a[:, 1], a[:, 2])
        deeper = world.grasp_geometry(pose, a[:, 0], a[:, 1] + 1.0, a[:, 2])  # the stack 1 mm higher
        p = ph.grasp_odds(st, geo).p_one
        slips.p_one.append(p)
        slips.states.append((st, geo, deeper))
        slips.material.append(obj)
        gap = float(world.grasp_geometry(pose).gap_mm)
        slips.hidden["contact_depth_mm"].append(max(ph.REACH_MM - gap, 0.0))
        for f in STATE_FIELDS:
            undefined = f in SECOND_LAYER_FIELDS and st.remaining < 2
            slips.hidden[f].append(np.nan if undefined else float(getattr(st, f)))
        i = int(np.argmax(p))
        sel = Selection.FINE if i < len(_ACTIONS) // 2 else Selection.COARSE
        return sel, (float(a[i, 0]), float(a[i, 1]), float(a[i, 2]))

    return choose


def collect(per_material: int, seed: int = 90) -> Slips:
    """Sensed trials on every object of MATERIALS, recording what the checks need."""
    slips = Slips({"depth": [], "touch": [], "ft": []}, {k: [] for k in HIDDEN}, [], [], [])
    for i, obj in enumerate(MATERIALS):
        with SimTrials(SimConfig(material=obj, seed=seed + i), cell_id=f"val{i}") as r:
            policy = ScriptedPolicy(r.world, r.cell, _record(slips, obj), sensing=True)
            for _ in range(per_material):
                r.trial(policy)
                assert policy.last_obs is not None
                obs = policy.last_obs.as_dict()
                slips.features["depth"].append(_depth_features(obs))
                slips.features["touch"].append(_touch_features(obs))
                slips.features["ft"].append(np.asarray(obs["pro"], dtype=np.float64))
    return slips


def _quad(x: np.ndarray) -> np.ndarray:
    return np.hstack([x, x**2])


def lomo_r2(x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> float:
    """R^2 of y predicted for each material by a linear ridge fitted on the other materials (pooled)."""
    pred = np.empty_like(y)
    for g in np.unique(groups):
        te = groups == g
        xtr, xte = _standardise(x[~te], x[te])
        pred[te] = ridge_fit_predict(xtr, y[~te], xte, lam=1e-2)
    return float(1.0 - np.sum((y - pred) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-12))


def within_std(y: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Per state, the std of y within its material: the trial-to-trial variation a policy must read."""
    out = np.empty_like(y)
    for g in np.unique(groups):
        out[groups == g] = y[groups == g].std()
    return out


def _moved_share(slips: Slips, field: str, std: np.ndarray, rows: np.ndarray) -> float:
    """Share of states (``rows``) whose best cell moves by a step or more when ``field`` changes by +/- one std
    (within the state's material; the contact depth by 1 mm)."""
    moved = 0
    states = [slips.states[i] for i in np.flatnonzero(rows)]
    for (st, geo, deeper), sd in zip(states, std, strict=True):
        best = int(np.argmax(ph.grasp_odds(st, geo).p_one))
        for sign in (-1.0, 1.0):
            if field == "contact_depth_mm":
                j = int(np.argmax(ph.grasp_odds(st, deeper if sign > 0 else geo).p_one))
            else:
                v = max(getattr(st, field) + sign * float(sd), 1e-6)
                moved_st = dataclasses.replace(st, **{field: v})  # type: ignore[arg-type]
                j = int(np.argmax(ph.grasp_odds(moved_st, geo).p_one))
            step = np.abs(_ACTIONS[j] - _ACTIONS[best]) / _STEPS[best]
            if (j >= len(_ACTIONS) // 2) != (best >= len(_ACTIONS) // 2) or step.max() >= 1.0 - 1e-9:
                moved += 1
                break
    return moved / max(len(states), 1)


def channels(features: dict[str, list[np.ndarray]]) -> dict[str, np.ndarray]:
    """Each channel's features as a matrix, and touch and F/T side by side as ``touch+ft``."""
    feats = {k: np.array(v) for k, v in features.items()}
    if all(k in feats for k in JOINT):
        feats["+".join(JOINT)] = np.hstack([feats[k] for k in JOINT])
    return feats


def identifiability(slips: Slips) -> dict[str, dict[str, Any]]:
    groups = np.array(slips.material)
    feats = channels(slips.features)
    out: dict[str, dict[str, Any]] = {}
    for name, channel in HIDDEN.items():
        y = np.array(slips.hidden[name])
        rows = np.isfinite(y)
        y, g = y[rows], groups[rows]
        share = _moved_share(slips, name, within_std(y, g), rows)
        r2 = {c: round(lomo_r2(f[rows], y, g), 3) for c, f in feats.items()}
        decisive = share >= DECISIVE_SHARE
        carried = r2[channel]
        out[name] = entry(
            {
                "r2": r2,
                "moved_share": round(share, 3),
                "decisive": decisive,
                "channel": channel,
                "states": int(rows.sum()),
            },
            f"moved_share >= {DECISIVE_SHARE:.0%} (decisive) -> R^2 from {channel} >= {R2_MIN}",
            "identifiability criterion of docs/sim.md, `ltdom sim validate`; channels from the mechanics (the slip's F/T reads the press, "
            "touch the fingertip's friction and the drag, the F/T's whole load against the pad's load touch "
            "reads the stack's compliance: decision 0019)",
            (not decisive) or carried >= R2_MIN,
        )
    return out


def complementarity(slips: Slips, seed: int = 0) -> dict[str, dict[str, Any]]:
    y = np.array(slips.p_one)
    idx = np.random.default_rng(seed).permutation(len(y))
    half = len(y) // 2
    feats = {k: np.array(v) for k, v in slips.features.items()}

    def r2(keys: tuple[str, ...]) -> float:
        x = np.hstack([feats[k] for k in keys])
        xtr, xte = _standardise(x[idx[:half]], x[idx[half:]])
        pred = ridge_fit_predict(_quad(xtr), y[idx[:half]], _quad(xte), lam=1e-2)
        yte = y[idx[half:]]
        return float(1.0 - np.sum((yte - pred) ** 2) / max(np.sum((yte - yte.mean(0)) ** 2), 1e-12))

    r = {
        "+".join(k): round(r2(k), 4)
        for k in (("depth",), ("depth", "touch"), ("depth", "ft"), ("depth", "touch", "ft"))
    }
    full = r["depth+touch+ft"]
    src = (
        "complementarity criterion of docs/sim.md, `ltdom sim validate`; Results (ablation studies): touch carries local contact events, the "
        "F/T the global contact forces, and both beat either alone"
    )
    return {
        "touch_beyond_ft_and_depth": entry(
            round(full - r["depth+ft"], 4), f">= {GAIN_MIN}", src, full - r["depth+ft"] >= GAIN_MIN, r2=r
        ),
        "ft_beyond_touch_and_depth": entry(
            round(full - r["depth+touch"], 4),
            f">= {GAIN_MIN}",
            src,
            full - r["depth+touch"] >= GAIN_MIN,
            r2=r,
        ),
    }


def senses(quick: bool) -> dict[str, Any]:
    """Both sections, on 80 (quick) or 250 slips per object."""
    slips = collect(80 if quick else 250)
    return {"identifiability": identifiability(slips), "complementarity": complementarity(slips)}


__all__ = [
    "HIDDEN",
    "JOINT",
    "channels",
    "collect",
    "complementarity",
    "identifiability",
    "lomo_r2",
    "senses",
]
