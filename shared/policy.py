"""The policy networks both sides build: the learner trains them, the actor loads their weights to act.

For now each loop is a stable-baselines3 MultiInputPolicy; the paper's multisensory encoder replaces its features
extractor in a later change without touching the wire format (weights travel as safetensors by name).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.sac.policies import MultiInputPolicy, SACPolicy

from shared.config import SACConfig
from shared.messages import Observation, PolicyParams
from shared.spaces import inner_action_space, observation_space, outer_action_space

LOOPS = ("outer", "inner")
VARIANT = "sb3-multiinput"


class PlaceholderEnv(gym.Env[Any, np.ndarray]):
    """Carries the spaces into stable-baselines3; the environment is the robot cells, so it never steps."""

    def __init__(self, action_space: gym.spaces.Box) -> None:
        self.observation_space: gym.spaces.Space[Any] = observation_space()
        self.action_space = action_space

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        raise RuntimeError("the learner trains from ingested episodes; PlaceholderEnv is never stepped")


def action_spaces() -> dict[str, gym.spaces.Box]:
    return {"outer": outer_action_space(), "inner": inner_action_space()}


def policy_kwargs(cfg: SACConfig) -> dict[str, Any]:
    return {"net_arch": list(cfg.net_arch)}


def build_policy(loop: str, cfg: SACConfig) -> MultiInputPolicy:
    """An inference-only policy for one loop, shaped exactly like the learner's."""
    policy = MultiInputPolicy(
        observation_space(), action_spaces()[loop], lambda _: cfg.learning_rate, **policy_kwargs(cfg)
    )
    policy.set_training_mode(False)
    return policy


def actor_arrays(policies: Mapping[str, SACPolicy]) -> dict[str, np.ndarray]:
    """The actor networks' weights keyed ``<loop>/<param>``: all an actor needs to act."""
    out: dict[str, np.ndarray] = {}
    for loop in LOOPS:
        for name, t in policies[loop].actor.state_dict().items():
            out[f"{loop}/{name}"] = t.detach().cpu().numpy().copy()
    return out


class DualPolicy:
    """The actor's copy of both loops; ``load`` swaps in a new PolicyParams atomically or not at all."""

    def __init__(self, cfg: SACConfig, seed: int = 0) -> None:
        torch.manual_seed(seed)
        self.policies = {loop: build_policy(loop, cfg) for loop in LOOPS}
        self.version: int | None = None

    def load(self, params: PolicyParams) -> None:
        """Load weights; raises ValueError (and keeps the old weights) if names or shapes do not match."""
        arrays = params.arrays()
        staged: dict[str, dict[str, torch.Tensor]] = {loop: {} for loop in LOOPS}
        for key, arr in arrays.items():
            loop, _, name = key.partition("/")
            if loop not in staged:
                raise ValueError(f"unknown tensor {key!r} in parameters v{params.version}")
            staged[loop][name] = torch.from_numpy(np.array(arr))
        for loop in LOOPS:
            current = self.policies[loop].actor.state_dict()
            if set(current) != set(staged[loop]):
                missing = sorted(set(current) ^ set(staged[loop]))[:5]
                raise ValueError(f"parameters v{params.version} do not fit the {loop} actor: {missing}")
            for name, t in staged[loop].items():
                if tuple(t.shape) != tuple(current[name].shape):
                    raise ValueError(
                        f"parameters v{params.version}: {loop}/{name} has shape {tuple(t.shape)}"
                    )
        for loop in LOOPS:
            self.policies[loop].actor.load_state_dict(staged[loop])
        self.version = params.version

    def act(self, loop: str, obs: Observation, deterministic: bool) -> np.ndarray:
        """Raw action in [-1, 1] for one loop."""
        with torch.no_grad():
            action, _ = self.policies[loop].predict(obs.as_dict(), deterministic=deterministic)
        return np.asarray(action, dtype=np.float32).reshape(-1)
