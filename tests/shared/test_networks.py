"""The paper's encoders (S7, Fig. 3B) and ablations (S8): shapes, layer settings, what each variant reads."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
import torch
from torch import nn

from shared.config import SACConfig
from shared.messages import PolicyParams
from shared.networks import (
    SPECS,
    CrossAttention,
    MultisensoryExtractor,
    MultisensoryPolicy,
    Variant,
    conv_encoder,
    parse_variant,
    vector_encoder,
    wire_variant,
)
from shared.policy import DualPolicy, actor_arrays, build_policies
from shared.spaces import OBS_SHAPES, observation_space
from tests.conftest import make_episode


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    """One thread, as the services run: on a busy 2-core machine more threads only contend."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


B = 5


def batch(seed: int = 0, n: int = B) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {k: torch.randn((n, *s), generator=g) for k, s in OBS_SHAPES.items()}


def test_base_encoders_shapes_and_layers() -> None:
    vis, tac = conv_encoder(1), conv_encoder(3)
    assert vis(torch.zeros(B, 1, 40, 40)).shape == (B, 32)
    assert tac(torch.zeros(B, 3, 25, 25)).shape == (B, 32)
    convs = [m for m in vis if isinstance(m, nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (16, (7, 7), (2, 2)),
        (32, (7, 7), (2, 2)),
    ]
    assert isinstance(vis[-2], nn.AdaptiveAvgPool2d)
    assert sum(isinstance(m, nn.ReLU) for m in vis) == 2
    for n in (6, 2):
        enc = vector_encoder(n)
        assert enc(torch.zeros(B, n)).shape == (B, 32)
        assert isinstance(enc[0], nn.Linear) and enc[0].out_features == 32


def test_cross_attention_fuses_two_fingers_into_one_token() -> None:
    ca = CrossAttention()
    assert len(ca.layers) == 2
    ind, thu = torch.randn(B, 32), torch.randn(B, 32)
    out = ca(ind, thu)
    assert out.shape == (B, 32)
    assert not torch.allclose(ca(ind, torch.randn(B, 32)), out)  # the thumb matters


def test_transformer_settings_and_token_order_does_not_matter() -> None:
    ext = MultisensoryExtractor(observation_space(), "ours")
    assert ext.transformer is not None and len(ext.transformer.layers) == 2
    layer = ext.transformer.layers[0]
    assert (
        layer.self_attn.num_heads == 8
        and layer.linear1.out_features == 64
        and layer.self_attn.embed_dim == 32
    )
    assert not any("pos" in name for name, _ in ext.named_parameters())
    obs = batch()
    with torch.no_grad():
        tokens = ext.sensor_tokens(obs)
        assert tokens.shape == (B, 5, 32)  # vis, ind, thu, c, pro
        out = ext.fuse(tokens, obs["aux"])
        shuffled = ext.fuse(tokens[:, [4, 2, 0, 3, 1]], obs["aux"])
    assert out.shape == (B, 64)
    torch.testing.assert_close(out, shuffled, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(
    ("variant", "encoders", "tokens"),
    [
        ("ours", {"vis", "ind", "thu", "pro", "aux"}, 5),
        ("OV", {"vis", "aux"}, 1),
        ("NT", {"vis", "pro", "aux"}, 2),
        ("NF", {"vis", "ind", "thu", "aux"}, 4),
        ("SL", {"vis", "ind", "thu", "pro"}, 5),
        ("NA", {"vis", "ind", "thu", "pro", "aux"}, 4),
        ("PB", {"aux"}, 0),
    ],
)
def test_each_variant_reads_only_its_senses(variant: str, encoders: set[str], tokens: int) -> None:
    ext = MultisensoryExtractor(observation_space(), variant)
    assert set(ext.encoders) == encoders
    obs = batch()
    with torch.no_grad():
        assert ext.sensor_tokens(obs).shape == (B, tokens, 32)
        out = ext(obs)
        assert out.shape == (B, 64)
        for key in OBS_SHAPES:
            changed = dict(obs)
            changed[key] = obs[key] + 1.0 + torch.randn_like(obs[key])
            moved = not torch.allclose(ext(changed), out)
            assert moved == (key in encoders), f"{variant} {'ignores' if not moved else 'reads'} {key}"
    assert (ext.transformer is not None) == SPECS[parse_variant(variant)].attention


def test_no_attention_variant_is_concatenation_and_mlp() -> None:
    ext = MultisensoryExtractor(observation_space(), "NA")
    assert ext.transformer is None and ext.cross is None
    linears = [m for m in ext.readout if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(5 * 32, 64), (64, 64)]


def test_heads_are_64_then_action_dim() -> None:
    policies = build_policies(SACConfig(), "ours")
    for loop, dim in (("outer", 1), ("inner", 4)):
        actor = policies[loop].actor
        lin = [m for m in actor.latent_pi if isinstance(m, nn.Linear)]
        assert [(m.in_features, m.out_features) for m in lin] == [(64, 64)]
        assert actor.mu.out_features == dim and actor.log_std.out_features == dim
        for q in policies[loop].critic.q_networks:
            shapes = [(m.in_features, m.out_features) for m in q if isinstance(m, nn.Linear)]
            assert shapes == [(64 + dim, 64), (64, 1)]
        assert isinstance(policies[loop], MultisensoryPolicy)


def test_loops_share_encoders_but_not_heads() -> None:
    p = build_policies(SACConfig(), "ours")
    assert p["inner"].actor.features_extractor is p["outer"].actor.features_extractor
    assert p["inner"].critic.features_extractor is p["outer"].critic.features_extractor
    assert p["inner"].critic.features_extractor is not p["inner"].actor.features_extractor
    assert p["inner"].actor.mu is not p["outer"].actor.mu
    arrays = actor_arrays(p)
    assert {k.split("/")[0] for k in arrays} == {"shared", "outer", "inner"}
    assert not any("features_extractor" in k for k in arrays)
    assert set(build_policies(SACConfig(), "SL")) == {"inner"}


def test_variant_names() -> None:
    assert parse_variant("sl") is Variant.SL and parse_variant("OURS") is Variant.OURS
    with pytest.raises(ValueError, match="known: ours, OV"):
        parse_variant("XX")
    assert wire_variant("nt") == "msenc1-NT" and len(wire_variant("ours")) <= 32


def _params(variant: str, version: int = 1) -> PolicyParams:
    arrays = actor_arrays(build_policies(SACConfig(), variant))
    return PolicyParams.build(
        version, arrays, variant=wire_variant(variant), updates=0, created_at=time.time()
    )


def test_actor_refuses_parameters_of_another_variant_and_keeps_its_own() -> None:
    pol = DualPolicy(SACConfig(), variant="ours")
    pol.load(_params("ours", 1))
    obs = make_episode(seed=3).inner_obs
    before = pol.act("inner", obs, deterministic=True)
    with pytest.raises(ValueError, match=r"variant 'msenc1-NT' but this actor runs 'msenc1-ours'"):
        pol.load(_params("NT", 2))
    tampered = PolicyParams.build(
        3,
        actor_arrays(build_policies(SACConfig(), "NT")),
        variant=wire_variant("ours"),
        updates=0,
        created_at=0.0,
    )
    with pytest.raises(ValueError, match="do not fit"):
        pol.load(tampered)
    assert pol.version == 1
    np.testing.assert_array_equal(pol.act("inner", obs, deterministic=True), before)


def test_policy_parameters_fit_the_wire_limit() -> None:
    from shared.messages import MAX_PARAMS_BYTES

    assert len(_params("ours").tensors) < MAX_PARAMS_BYTES / 20


def test_actor_sampling_is_seeded_and_deterministic_mode_is_the_mean() -> None:
    params = _params("ours")
    a, b = DualPolicy(SACConfig(), seed=4), DualPolicy(SACConfig(), seed=4)
    a.load(params)
    b.load(params)
    obs = make_episode(seed=1).inner_obs
    draws = [a.act("inner", obs, deterministic=False) for _ in range(3)]
    np.testing.assert_array_equal(draws[0], b.act("inner", obs, deterministic=False))
    assert not np.array_equal(draws[0], draws[1])
    det = a.act("inner", obs, deterministic=True)
    np.testing.assert_array_equal(det, a.act("inner", obs, deterministic=True))
    assert np.all(np.abs(det) <= 1.0) and det.shape == (4,)


def test_a_share_of_training_actions_is_uniform_and_evaluation_never_explores() -> None:
    params = _params("ours", 1)
    obs = make_episode(seed=1).inner_obs
    sampled = DualPolicy(SACConfig(explore_uniform=0.0), seed=2)
    mixed = DualPolicy(SACConfig(explore_uniform=0.5), seed=2)
    for p in (sampled, mixed):
        p.load(params)
        log_std = p.policies["inner"].actor.log_std
        assert isinstance(log_std, torch.nn.Linear)
        with torch.no_grad():  # a policy that has converged: its own samples are its mean
            log_std.weight.zero_()
            log_std.bias.fill_(-20.0)
    det = sampled.act("inner", obs, deterministic=True)
    for _ in range(20):
        np.testing.assert_array_equal(mixed.act("inner", obs, deterministic=True), det)
    own = np.stack([sampled.act("inner", obs, deterministic=False) for _ in range(400)])
    got = np.stack([mixed.act("inner", obs, deterministic=False) for _ in range(400)])
    assert np.abs(own - det).max() < 1e-3
    uniform = np.abs(got - det).max(axis=1) > 1e-3
    assert 0.4 < uniform.mean() < 0.6
    assert got[uniform].min() < -0.9 and got[uniform].max() > 0.9
    with pytest.raises(ValueError):
        SACConfig(explore_uniform=1.5)


def test_single_loop_actor_always_selects_the_coarse_whole_range() -> None:
    from shared.spaces import Selection, select

    pol = DualPolicy(SACConfig(), variant="SL")
    pol.load(_params("SL"))
    obs = make_episode(seed=2).outer_obs
    assert select(float(pol.act("outer", obs, deterministic=False)[0])) is Selection.COARSE
    assert pol.act("inner", obs, deterministic=True).shape == (4,)


def test_running_norm_matches_the_data_statistics_and_travels_with_the_weights() -> None:
    from shared.networks import RunningNorm

    norm = RunningNorm({"vis": 1, "pro": 6})
    g = torch.Generator().manual_seed(1)
    chunks = [
        {
            "vis": 3.0 + 2.0 * torch.randn(n, 1, 40, 40, generator=g),
            "pro": torch.randn(n, 6, generator=g) * 0.01,
        }
        for n in (1, 4, 1, 7)
    ]
    identity = norm({"vis": chunks[0]["vis"], "pro": chunks[0]["pro"]})
    torch.testing.assert_close(identity["vis"], chunks[0]["vis"])  # no statistics yet: unchanged
    for c in chunks:
        norm.update(c)
    vis = torch.cat([c["vis"] for c in chunks])
    pro = torch.cat([c["pro"] for c in chunks])
    torch.testing.assert_close(norm.vis_mean, vis.mean().reshape(1), rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(norm.vis_var, vis.var(unbiased=False).reshape(1), rtol=1e-3, atol=1e-4)
    torch.testing.assert_close(norm.pro_var, pro.var(0, unbiased=False), rtol=1e-3, atol=1e-9)
    out = norm({"vis": vis, "pro": pro})
    assert abs(float(out["pro"].std()) - 1.0) < 0.1 and float(out["vis"].abs().max()) <= RunningNorm.CLIP
    assert float(norm.count) == 13.0
    ext = MultisensoryExtractor(observation_space(), "ours")
    assert ext.norm is not None and "norm.vis_mean" in ext.state_dict()


def test_running_norm_keeps_a_noise_only_fingertip_quiet() -> None:
    """The thumb out of contact and the index's beta shear on paper carry only noise; standardised to unit
    variance they would be as loud as the index's load, a per-episode fingerprint the critic memorises."""
    from shared.networks import RunningNorm

    g = torch.Generator().manual_seed(3)
    n = 64
    load = 0.3 * torch.rand(n, 1, 1, 1, generator=g)
    ind = torch.cat(
        (
            -1.5 * load * torch.ones(n, 1, 25, 25),
            0.005 * torch.randn(n, 1, 25, 25, generator=g),
            load.expand(n, 1, 25, 25),
        ),
        dim=1,
    )
    thu = 0.005 * torch.randn(n, 3, 25, 25, generator=g)
    norm = RunningNorm({"ind": 3, "thu": 3, "pro": 6})
    pro = 0.001 * torch.randn(n, 6, generator=g)  # not a fingertip: standardised as before
    norm.update({"ind": ind, "thu": thu, "pro": pro})
    out = norm({"ind": ind, "thu": thu, "pro": pro})
    assert abs(float(out["ind"][:, 2].std()) - 1.0) < 0.05  # the signal channel: unit variance
    # noise is divided by a tenth of the loudest fingertip channel's std at least, not by its own
    loudest = float(ind[:, 0].std())
    assert float(out["ind"][:, 1].std()) < 1.1 * 0.005 / (0.1 * loudest) < 0.5
    assert float(out["thu"].std()) < 1.1 * 0.005 / (0.1 * loudest)
    assert abs(float(out["pro"].std()) - 1.0) < 0.1
