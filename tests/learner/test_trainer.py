from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from learner.trainer import DualSAC
from shared.config import SACConfig
from tests.conftest import make_episode


def test_checkpoint_restores_policy_outputs_and_optimizer(tmp_path: Path) -> None:
    cfg = SACConfig(learning_starts=4, batch_size=8)
    sac = DualSAC(cfg)
    for i in range(12):
        sac.add(make_episode(seq=i, seed=i, reward=float(i % 2)), float(i % 2))
    losses = sac.train(6)
    assert {"inner/critic", "outer/actor"} <= set(losses)
    assert sac.updates == 6
    probe = make_episode(seed=99).inner_obs
    before = sac.act("inner", probe)
    sac.save(tmp_path, {"param_version": 3})
    loaded = DualSAC.load(cfg, tmp_path)
    assert loaded is not None
    sac2, meta = loaded
    assert meta["param_version"] == 3 and sac2.updates == 6
    np.testing.assert_allclose(sac2.act("inner", probe), before, rtol=0, atol=1e-6)
    opt_a = sac.models["inner"].critic.optimizer.state_dict()["state"]
    opt_b = sac2.models["inner"].critic.optimizer.state_dict()["state"]
    assert opt_a.keys() == opt_b.keys() and len(opt_a) > 0
    for k in opt_a:
        assert torch.equal(opt_a[k]["exp_avg"], opt_b[k]["exp_avg"])


def test_no_training_before_learning_starts() -> None:
    sac = DualSAC(SACConfig(learning_starts=10))
    for i in range(3):
        sac.add(make_episode(seq=i, seed=i), 1.0)
    assert sac.train(3) == {}
    assert sac.updates == 0


def test_checkpoint_is_atomic_pointer(tmp_path: Path) -> None:
    sac = DualSAC(SACConfig())
    first = sac.save(tmp_path, {})
    second = sac.save(tmp_path, {})
    assert (tmp_path / "latest").read_text() == second.name
    assert first.exists() and second.exists()
    assert not list(tmp_path.glob("*.tmp"))
    sac.save(tmp_path, {})
    assert len([p for p in tmp_path.glob("ckpt-*") if p.is_dir()]) == 2
