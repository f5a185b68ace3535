"""Dual-loop SAC on stable-baselines3, fed from stored episodes instead of an environment.

Every episode has length one and yields two transitions with the same binary reward: the outer loop's
(observation, selection output) and the inner loop's (observation with aux = (selection, 1), raw action).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.logger import configure

from shared.config import SACConfig
from shared.messages import Episode, Observation
from shared.policy import LOOPS, PlaceholderEnv, action_spaces, actor_arrays, policy_kwargs

CHECKPOINT_POINTER = "latest"


def _batched(obs: Observation) -> dict[str, np.ndarray]:
    return {k: v[None, ...] for k, v in obs.as_dict().items()}


class DualSAC:
    """Two SAC models (outer, inner) trained on the same rewards."""

    def __init__(self, cfg: SACConfig, models: dict[str, SAC] | None = None) -> None:
        self.cfg = cfg
        self.models = models or {loop: self._new(loop) for loop in LOOPS}
        for m in self.models.values():
            m.set_logger(configure(None, []))
        self.last_losses: dict[str, float] = {}

    def _new(self, loop: str) -> SAC:
        c = self.cfg
        return SAC(
            "MultiInputPolicy",
            PlaceholderEnv(action_spaces()[loop]),
            learning_rate=c.learning_rate,
            buffer_size=c.buffer_size,
            learning_starts=c.learning_starts,
            batch_size=c.batch_size,
            gamma=c.gamma,
            gradient_steps=c.gradient_steps,
            policy_kwargs=policy_kwargs(c),
            seed=c.seed + (0 if loop == "outer" else 1),
            device="cpu",
            verbose=0,
        )

    @property
    def updates(self) -> int:
        return int(self.models["inner"]._n_updates)

    @property
    def buffer_size(self) -> int:
        return int(self.models["inner"].replay_buffer.size()) if self.models["inner"].replay_buffer else 0

    def add(self, ep: Episode, reward: float) -> None:
        """Add both transitions of a rewarded episode to the replay buffers."""
        transitions = {
            "outer": (ep.outer_obs, ep.outer_raw),
            "inner": (ep.inner_obs, ep.inner_raw),
        }
        for loop, (obs, action) in transitions.items():
            buf = self.models[loop].replay_buffer
            if not isinstance(buf, DictReplayBuffer):
                raise TypeError("MultiInputPolicy must come with a DictReplayBuffer")
            o = _batched(obs)
            buf.add(
                o,
                o,
                np.asarray(action, dtype=np.float32)[None, :],
                np.array([reward]),
                np.array([True]),
                [{}],
            )

    def train(self, gradient_steps: int) -> dict[str, float]:
        """Run gradient steps on both loops once enough transitions are buffered; returns the last losses."""
        if self.buffer_size < max(self.cfg.learning_starts, 1) or gradient_steps <= 0:
            return {}
        losses: dict[str, float] = {}
        for loop, model in self.models.items():
            model.train(gradient_steps=gradient_steps, batch_size=self.cfg.batch_size)
            values = model.logger.name_to_value
            for src, dst in (
                ("train/actor_loss", "actor"),
                ("train/critic_loss", "critic"),
                ("train/ent_coef", "entropy_coef"),
            ):
                if src in values:
                    losses[f"{loop}/{dst}"] = float(values[src])
            model.logger.dump(model._n_updates)
        self.last_losses = losses
        return losses

    def actor_arrays(self) -> dict[str, np.ndarray]:
        return actor_arrays({loop: m.policy for loop, m in self.models.items()})

    def act(self, loop: str, obs: Observation) -> np.ndarray:
        """Deterministic action of the learner's own copy (used to check restarts)."""
        action, _ = self.models[loop].predict(obs.as_dict(), deterministic=True)
        return np.asarray(action, dtype=np.float32)

    # --- checkpoints -------------------------------------------------------------------------------------

    def save(self, root: Path, extra: dict[str, Any]) -> Path:
        """Write a checkpoint directory atomically and point ``latest`` at it; keeps the previous one."""
        root.mkdir(parents=True, exist_ok=True)
        name = f"ckpt-{self.updates:09d}-{time.time_ns()}"
        tmp = root / (name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        for loop, model in self.models.items():
            model.save(tmp / f"{loop}.zip")
        (tmp / "meta.json").write_text(json.dumps({"updates": self.updates, **extra}))
        for f in tmp.iterdir():
            _fsync_file(f)
        _fsync_dir(tmp)
        final = root / name
        os.replace(tmp, final)
        _fsync_dir(root)
        _atomic_write(root / CHECKPOINT_POINTER, name.encode())
        for old in sorted(root.glob("ckpt-*")):
            if old.name not in {name, _previous(root, name)} and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
        return final

    @classmethod
    def load(cls, cfg: SACConfig, root: Path) -> tuple[DualSAC, dict[str, Any]] | None:
        """Load the checkpoint ``latest`` names, or None when there is none."""
        pointer = root / CHECKPOINT_POINTER
        if not pointer.exists():
            return None
        d = root / pointer.read_text().strip()
        models = {}
        for loop in LOOPS:
            models[loop] = SAC.load(
                d / f"{loop}.zip",
                env=PlaceholderEnv(action_spaces()[loop]),
                device="cpu",
                custom_objects={"learning_rate": cfg.learning_rate, "batch_size": cfg.batch_size},
            )
        meta = json.loads((d / "meta.json").read_text())
        return cls(cfg, models), meta


def _previous(root: Path, current: str) -> str:
    dirs = sorted(
        p.name
        for p in root.glob("ckpt-*")
        if p.is_dir() and p.name != current and not p.name.endswith(".tmp")
    )
    return dirs[-1] if dirs else ""


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def set_threads(n: int) -> None:
    torch.set_num_threads(n)
