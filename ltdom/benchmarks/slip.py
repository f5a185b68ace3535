"""Slip module benchmark: the fast path (object crops, one channels-last batch, bfloat16 where the CPU has it
natively) next to the full-frame float32 reference (12 rotations at 640x480 in one batch), on the same
held-out scenes in the same run.

Each timing covers what the actor waits for: segmentation of the RGB-D frame plus the 12 rotations, the best
pixel, its depth and the hand-eye transform. ``agree_2px`` is the share of scenes whose two chosen slip points
lie within 2 px of each other (in the camera image).
"""

from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from actor.slip.data import KINDS, synthetic_scene
from actor.slip.planner import DEFAULT_WEIGHTS, SlipConfig, SlipPlanner


def _pct(values: list[float], q: float) -> float:
    return round(float(np.percentile(np.asarray(values), q)), 1)


def run(
    scenes: int = 40, threads: int = 2, weights: Path | None = None, seed: int = 20_000
) -> dict[str, Any]:
    torch.set_num_threads(threads)
    cfg = SlipConfig(weights=weights or DEFAULT_WEIGHTS)
    planner = SlipPlanner.from_config(cfg)
    frames = []
    for i in range(scenes):
        rng = np.random.default_rng([seed, i])
        sc = synthetic_scene(rng, seed + i, KINDS)
        frames.append(sc)
    warm = frames[0]
    planner.plan(warm.frame, warm.hand_eye, fast=True)
    planner.plan(warm.frame, warm.hand_eye, fast=False)
    fast_ms, ref_ms, seg_ms, dist, dir_same = [], [], [], [], []
    for sc in frames:
        t0 = time.perf_counter()
        planner.segmenter.segment(sc.frame)
        seg_ms.append((time.perf_counter() - t0) * 1000.0)
        t0 = time.perf_counter()
        fast = planner.plan(sc.frame, sc.hand_eye, fast=True)
        fast_ms.append((time.perf_counter() - t0) * 1000.0)
        t0 = time.perf_counter()
        ref = planner.plan(sc.frame, sc.hand_eye, fast=False)
        ref_ms.append((time.perf_counter() - t0) * 1000.0)
        dist.append(float(np.hypot(fast.u - ref.u, fast.v - ref.v)))
        dir_same.append(fast.direction_deg == ref.direction_deg)
    fast_p50, ref_p50 = _pct(fast_ms, 50), _pct(ref_ms, 50)
    return {
        "benchmark": "slip",
        "scenes": scenes,
        "threads": threads,
        "image": "640x480",
        "rotations": 12,
        "fast_p50_ms": fast_p50,
        "fast_p99_ms": _pct(fast_ms, 99),
        "reference_p50_ms": ref_p50,
        "reference_p99_ms": _pct(ref_ms, 99),
        "segmentation_p50_ms": _pct(seg_ms, 50),
        "speedup_p50": round(ref_p50 / fast_p50, 2) if fast_p50 > 0 else None,
        "agree_2px": round(float(np.mean(np.asarray(dist) <= 2.0)), 4),
        "max_point_difference_px": round(float(np.max(dist)), 2),
        "same_direction": round(float(np.mean(dir_same)), 4),
        "fast_precision": "bfloat16" if planner.bf16 else "float32",
        "reference_precision": "float32",
        "weights": str(cfg.weights),
        "torch": torch.__version__,
        "cpu": platform.processor() or platform.machine(),
        "loadavg_1min": round(_loadavg(), 2),
    }


def _loadavg() -> float:
    try:
        import os

        return os.getloadavg()[0]
    except OSError:
        return float("nan")
