"""Learning in simulation: train a policy variant from scratch on two simulated cells, evaluate it on scenarios.

Training reproduces the paper's set-up: two cells (printer paper, winter fabric) feed one learner; each
episode's transitions go into the replay buffer, the learner runs ``gradient_steps`` updates per episode and
publishes parameters to the cells every ``publish_every_updates`` updates, through the same PolicyParams
(safetensors) path an actor uses. Evaluation runs the actor's deterministic (eval-mode) policy for N trials
per scenario on a fresh, differently seeded cell and counts layers lifted: 1 is a success, 0 and 2+ are the
failure kinds. The reward is the sim's own layer count, as the reward service trusts it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from actor.episode import run_trial
from hardware.cell import Cell, SceneInfo
from hardware.factory import CellConfig, build_cell
from shared.config import ConfigError, SACConfig
from shared.messages import Mode, PolicyParams, RewardReply
from shared.networks import Variant, parse_variant
from shared.policy import DualPolicy
from shared.spaces import Selection

TRAIN_MATERIALS = ("printer_paper", "winter_fabric")
"""The paper's two training environments (Results, first paragraph)."""
EVAL_SEED_OFFSET = 10_000
"""Evaluation cells are seeded apart from training cells so that no stack is seen twice."""


# ---------------------------------------------------------------- scenarios


@dataclass(frozen=True)
class Scenario:
    """One evaluation condition: a simulated cell's settings plus a label and a group for the tables."""

    name: str
    sim: Mapping[str, Any]
    group: str = "custom"

    @property
    def material(self) -> str:
        return str(self.sim.get("material", "printer_paper"))


#: The paper's test objects (Fig. 4, Fig. 6D) by the names the sim uses, and the group each belongs to.
PAPER_OBJECTS: tuple[tuple[str, str], ...] = (
    ("printer_paper", "train"),
    ("winter_fabric", "train"),
    ("coated_paper", "unseen"),
    ("plastic_paper", "unseen"),
    ("hotel_towel", "unseen"),
    ("t_shirt", "unseen"),
    ("summer_fabric", "unseen"),
)
PAPER_TILTS = (30.0, 60.0)
PAPER_SIZES = {"small": (105.0, 148.0), "large": (420.0, 594.0)}  # A6 and A2 next to the default A4


def known_materials() -> set[str]:
    from hardware.sim.world import MATERIALS

    return set(MATERIALS)


def default_scenarios(materials: Iterable[str] | None = None) -> tuple[list[Scenario], list[str]]:
    """The paper's evaluation grid restricted to what the sim knows; returns (scenarios, skipped names)."""
    known = set(materials) if materials is not None else known_materials()
    out: list[Scenario] = []
    skipped: list[str] = []
    for name, group in PAPER_OBJECTS:
        if name in known:
            out.append(Scenario(name, {"material": name}, group))
        else:
            skipped.append(name)
    for m in TRAIN_MATERIALS:
        if m not in known:
            continue
        for tilt in PAPER_TILTS:
            out.append(Scenario(f"{m}@tilt{int(tilt)}", {"material": m, "tilt_deg": tilt}, f"tilt{int(tilt)}"))
    if "printer_paper" in known:
        for label, size in PAPER_SIZES.items():
            out.append(
                Scenario(f"printer_paper@{label}", {"material": "printer_paper", "stack_size_mm": size}, "size")
            )
    return out, skipped


def register_materials(spec: Mapping[str, Any]) -> list[str]:
    """Add the scenario file's materials to the sim: each is a known ``base`` with some constants changed."""
    from hardware.sim.world import MATERIALS

    added = []
    for name, fields in spec.items():
        if not isinstance(fields, Mapping):
            raise ConfigError(f"materials.{name}: expected a mapping of constants")
        fields = dict(fields)
        base = str(fields.pop("base", "printer_paper"))
        if base not in MATERIALS:
            raise ConfigError(f"materials.{name}.base: unknown material {base!r}; known: {', '.join(MATERIALS)}")
        known_fields = {f.name for f in dataclasses.fields(MATERIALS[base])}
        bad = sorted(set(fields) - known_fields)
        if bad:
            raise ConfigError(f"materials.{name}: unknown constants {bad}; known: {sorted(known_fields)}")
        try:
            MATERIALS[str(name)] = dataclasses.replace(MATERIALS[base], **fields)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"materials.{name}: {exc}") from None
        added.append(str(name))
    return added


def load_scenarios(path: Path) -> list[Scenario]:
    """Read a scenario file: optional ``materials`` (new materials) and a list of ``scenarios``.

    Each scenario has a ``name``, a ``material`` (or any SimConfig field under ``sim``), optional ``tilt_deg``
    and ``group``. Errors are one line naming the entry.
    """
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read scenario file {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"scenario file {path} is not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(doc, Mapping) or not isinstance(doc.get("scenarios"), list) or not doc["scenarios"]:
        raise ConfigError(f"scenario file {path} needs a non-empty 'scenarios' list")
    extra = set(doc) - {"materials", "scenarios"}
    if extra:
        raise ConfigError(f"scenario file {path}: unknown top-level keys {sorted(extra)}")
    register_materials(doc.get("materials") or {})
    out: list[Scenario] = []
    for i, entry in enumerate(doc["scenarios"]):
        if not isinstance(entry, Mapping) or "name" not in entry:
            raise ConfigError(f"scenarios[{i}]: expected a mapping with a 'name'")
        entry = dict(entry)
        extra = set(entry) - {"name", "material", "tilt_deg", "group", "sim"}
        if extra:
            raise ConfigError(f"scenarios[{i}] ({entry['name']}): unknown keys {sorted(extra)}")
        sim = dict(entry.get("sim") or {})
        for key in ("material", "tilt_deg"):
            if key in entry:
                sim[key] = entry[key]
        scn = Scenario(str(entry["name"]), sim, str(entry.get("group", "custom")))
        try:
            cell_config(scn, seed=0)
        except ConfigError as exc:
            raise ConfigError(f"scenarios[{i}] ({scn.name}): {exc}") from None
        out.append(scn)
    return out


def cell_config(scn: Scenario, seed: int) -> CellConfig:
    from pydantic import ValidationError

    from hardware.sim.world import SimConfig

    try:
        sim = SimConfig.model_validate({**scn.sim, "seed": seed})
    except ValidationError as exc:
        raise ConfigError("; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())) from None
    return CellConfig(sim=sim)


def make_cell(scn: Scenario, seed: int, cell_id: str = "eval") -> Cell:
    return build_cell(cell_config(scn, seed), cell_id)


# ---------------------------------------------------------------- statistics


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


@dataclass
class Tally:
    """Outcome counts of a set of trials."""

    trials: int = 0
    success: int = 0
    zero: int = 0
    multi: int = 0
    aborted: int = 0
    coarse: int = 0
    by_material: dict[str, list[int]] = field(default_factory=dict)  # material -> [episodes, coarse]

    def add(self, layers: int | None, selection: int, material: str) -> None:
        self.trials += 1
        if layers == 1:
            self.success += 1
        elif layers is None or layers == 0:
            self.zero += 1
        else:
            self.multi += 1
        coarse = int(selection == int(Selection.COARSE))
        self.coarse += coarse
        m = self.by_material.setdefault(material, [0, 0])
        m[0] += 1
        m[1] += coarse

    def summary(self) -> dict[str, Any]:
        n = max(self.trials, 1)
        lo, hi = wilson(self.success, self.trials)
        return {
            "trials": self.trials,
            "success": self.success / n,
            "wilson95": [lo, hi],
            "fail_zero_layers": self.zero / n,
            "fail_multi_layers": self.multi / n,
            "aborted": self.aborted,
            "coarse_share": self.coarse / n,
            "coarse_share_by_material": {k: v[1] / max(v[0], 1) for k, v in self.by_material.items()},
        }


def sim_reward(episode_id: str, scene: SceneInfo, layers: int | None, _color: np.ndarray) -> RewardReply:
    """Reward from the sim's layer count: 1 for exactly one layer lifted."""
    return RewardReply(episode_id, float(layers == 1), layers, None, False, "sim layer count", 1.0)


def run_trials(
    cell: Cell, policy: DualPolicy, n: int, mode: Mode, tally: Tally, on_episode: Callable[..., None] | None = None
) -> None:
    """``n`` trials on ``cell``; recycles the stack when the trial says so; an aborted trial is retried."""
    seq = 0
    aborts_in_row = 0
    while tally.trials < n:
        try:
            trial = run_trial(cell, policy, cell_id=cell.cell_id, seq=seq, mode=mode, reward_fn=sim_reward)
        except Exception as exc:
            cell.safe_stop()
            tally.aborted += 1
            aborts_in_row += 1
            if aborts_in_row >= 20:
                raise RuntimeError(f"cell {cell.cell_id}: 20 trials in a row aborted, last: {exc}") from exc
            cell.recycler.reset()
            continue
        aborts_in_row = 0
        seq += 1
        ep = trial.episode
        tally.add(ep.layers_lifted, ep.selection, ep.scene.material)
        if on_episode is not None:
            on_episode(ep)
        if trial.reset:
            cell.recycler.reset()


def evaluate(
    policy: DualPolicy, scenarios: Sequence[Scenario], trials: int, seed: int
) -> dict[str, dict[str, Any]]:
    """Deterministic (eval-mode) success of ``policy`` on each scenario, ``trials`` trials each."""
    out: dict[str, dict[str, Any]] = {}
    for k, scn in enumerate(scenarios):
        tally = Tally()
        with make_cell(scn, EVAL_SEED_OFFSET + 97 * seed + k, "eval") as cell:
            run_trials(cell, policy, trials, Mode.EVAL, tally)
        out[scn.name] = {"group": scn.group, "material": scn.material, **tally.summary()}
    return out


# ---------------------------------------------------------------- training


@dataclass
class Curve:
    """Per-episode training outcomes, in the order the learner stored them."""

    material: list[str] = field(default_factory=list)
    reward: list[float] = field(default_factory=list)
    coarse: list[int] = field(default_factory=list)

    def binned(self, width: int) -> dict[str, Any]:
        """Success and coarse share per block of ``width`` episodes, overall and per material."""
        out: dict[str, Any] = {"episodes": [], "success": [], "coarse_share": [], "by_material": {}}
        mats = sorted(set(self.material))
        for m in mats:
            out["by_material"][m] = []
        for start in range(0, len(self.reward), width):
            end = min(start + width, len(self.reward))
            r = self.reward[start:end]
            out["episodes"].append(end)
            out["success"].append(float(np.mean(r)))
            out["coarse_share"].append(float(np.mean(self.coarse[start:end])))
            for m in mats:
                rm = [x for x, mm in zip(r, self.material[start:end], strict=True) if mm == m]
                out["by_material"][m].append(float(np.mean(rm)) if rm else None)
        return out


def publish(sac: Any, version: int, policies: Sequence[DualPolicy]) -> None:
    params = PolicyParams.build(
        version, sac.actor_arrays(), variant=policies[0].wire_variant, updates=sac.updates, created_at=time.time()
    )
    for p in policies:
        p.load(params)


def train_variant(
    variant: str | Variant,
    seed: int,
    episodes: int,
    *,
    sac_cfg: SACConfig | None = None,
    materials: Sequence[str] = TRAIN_MATERIALS,
    publish_every_updates: int = 15,
    eval_at: Sequence[int] = (),
    on_eval: Callable[[int, DualPolicy], None] | None = None,
    progress: Callable[[int, float], None] | None = None,
    sim_overrides: Mapping[str, Any] | None = None,
) -> tuple[Any, Curve, float]:
    """Train a fresh learner on one cell per material, episodes interleaved; returns (learner, curve, seconds).

    ``on_eval(episodes_done, policy)`` is called with a deterministic copy of the current policy at each
    count in ``eval_at``.
    """
    from learner.trainer import DualSAC

    v = parse_variant(variant)
    cfg = (sac_cfg or SACConfig()).model_copy(update={"seed": seed})
    sac = DualSAC(cfg, v)
    cells = [
        make_cell(Scenario(m, {"material": m, **(sim_overrides or {})}), seed, f"c{i}")
        for i, m in enumerate(materials)
    ]
    actors = [DualPolicy(cfg, seed=1000 * seed + i + 1, variant=v) for i in range(len(cells))]
    version = 0
    publish(sac, version, actors)
    published_at = 0
    curve = Curve()
    tallies = [Tally() for _ in cells]
    t0 = time.perf_counter()
    pending = sorted(set(eval_at))
    try:
        for c in cells:
            c.__enter__()
        for e in range(episodes):
            i = e % len(cells)
            target = tallies[i].trials + 1
            stored: list[Any] = []
            run_trials(cells[i], actors[i], target, Mode.TRAIN, tallies[i], stored.append)
            ep = stored[-1]
            reward = float(ep.reward if ep.reward is not None else 0.0)
            sac.add(ep, reward)
            curve.material.append(ep.scene.material)
            curve.reward.append(reward)
            curve.coarse.append(int(ep.selection == int(Selection.COARSE)))
            sac.train(cfg.gradient_steps)
            if sac.updates - published_at >= publish_every_updates:
                version += 1
                publish(sac, version, actors)
                published_at = sac.updates
            if pending and e + 1 == pending[0]:
                pending.pop(0)
                if on_eval is not None:
                    on_eval(e + 1, snapshot(sac, cfg, v))
            if progress is not None:
                progress(e + 1, time.perf_counter() - t0)
    finally:
        for c in cells:
            c.__exit__(None, None, None)
    return sac, curve, time.perf_counter() - t0


def snapshot(sac: Any, cfg: SACConfig, variant: Variant) -> DualPolicy:
    """An actor-side copy of the learner's current policy, as a cell would load it."""
    p = DualPolicy(cfg, seed=0, variant=variant)
    p.load(
        PolicyParams.build(0, sac.actor_arrays(), variant=p.wire_variant, updates=sac.updates, created_at=0.0)
    )
    return p


def random_policy(cfg: SACConfig, variant: Variant, seed: int) -> DualPolicy:
    """An untrained policy acting stochastically: the random baseline, explored as training starts."""
    from learner.trainer import DualSAC

    return snapshot(DualSAC(cfg.model_copy(update={"seed": seed}), variant), cfg, variant)


# ---------------------------------------------------------------- the benchmark


@dataclass
class BenchOptions:
    variants: list[Variant]
    episodes: int = 1700
    seeds: int = 3
    trials: int = 200
    at: int = 600
    curve_bin: int = 50
    scenarios: list[Scenario] | None = None
    checkpoint_dir: Path | None = None
    sac: SACConfig = field(default_factory=SACConfig)


def _mean_over(runs: list[dict[str, Any]], key: str) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, list[float]]] = {}
    for r in runs:
        for scn, res in r.get(key, {}).items():
            out.setdefault(r["variant"], {}).setdefault(scn, []).append(res["success"])
    return {v: {s: float(np.mean(x)) for s, x in d.items()} for v, d in out.items()}


def aggregate(runs: list[dict[str, Any]], curve_bin: int) -> dict[str, Any]:
    """Means over seeds: final and at-N success per scenario, coarse share per material, mean curves."""
    coarse: dict[str, dict[str, list[float]]] = {}
    fails: dict[str, dict[str, dict[str, list[float]]]] = {}
    for r in runs:
        for scn, res in r.get("final", {}).items():
            for m, share in res["coarse_share_by_material"].items():
                if res["group"] in ("train", "unseen"):
                    coarse.setdefault(r["variant"], {}).setdefault(m, []).append(share)
            f = fails.setdefault(r["variant"], {}).setdefault(scn, {"zero": [], "multi": []})
            f["zero"].append(res["fail_zero_layers"])
            f["multi"].append(res["fail_multi_layers"])
    curves: dict[str, Any] = {}
    for v in sorted({r["variant"] for r in runs}):
        rs = [r for r in runs if r["variant"] == v and "curve" in r]
        if not rs:
            continue
        n = min(len(r["curve"]["success"]) for r in rs)
        curves[v] = {
            "episodes": rs[0]["curve"]["episodes"][:n],
            "success": [float(np.mean([r["curve"]["success"][i] for r in rs])) for i in range(n)],
            "coarse_share": [float(np.mean([r["curve"]["coarse_share"][i] for r in rs])) for i in range(n)],
            "seeds": len(rs),
        }
    return {
        "final": _mean_over(runs, "final"),
        "at_600": _mean_over(runs, "at"),
        "coarse_share": {v: {m: float(np.mean(x)) for m, x in d.items()} for v, d in coarse.items()},
        "failures": {
            v: {s: {k: float(np.mean(x)) for k, x in d.items()} for s, d in sc.items()} for v, sc in fails.items()
        },
        "curves": curves,
        "curve_bin": curve_bin,
    }


def run_one(opts: BenchOptions, variant: Variant, seed: int, log: Callable[[str], None]) -> dict[str, Any]:
    """Train one variant with one seed, evaluate at ``opts.at`` and at the end."""
    scenarios = opts.scenarios if opts.scenarios is not None else default_scenarios()[0]
    record: dict[str, Any] = {"variant": variant.value, "seed": seed, "episodes": opts.episodes}

    def on_eval(done: int, policy: DualPolicy) -> None:
        t = time.perf_counter()
        record["at"] = evaluate(policy, scenarios, opts.trials, seed)
        record["at_episodes"] = done
        log(f"{variant.value} seed {seed}: evaluated at {done} episodes in {time.perf_counter() - t:.0f} s")

    last = [0.0]

    def progress(done: int, elapsed: float) -> None:
        if elapsed - last[0] >= 60.0:
            last[0] = elapsed
            log(f"{variant.value} seed {seed}: {done}/{opts.episodes} episodes, {elapsed:.0f} s")

    eval_at = [opts.at] if 0 < opts.at < opts.episodes else []
    sac, curve, train_s = train_variant(
        variant, seed, opts.episodes, sac_cfg=opts.sac, eval_at=eval_at, on_eval=on_eval, progress=progress
    )
    record["train_s"] = train_s
    record["updates"] = sac.updates
    record["curve"] = curve.binned(opts.curve_bin)
    record["train_success"] = float(np.mean(curve.reward)) if curve.reward else 0.0
    t = time.perf_counter()
    final = snapshot(sac, opts.sac, variant)
    record["final"] = evaluate(final, scenarios, opts.trials, seed)
    if opts.at >= opts.episodes:
        record["at"] = record["final"]
    record["eval_s"] = time.perf_counter() - t
    if opts.checkpoint_dir is not None:
        d = opts.checkpoint_dir / f"{variant.value}-seed{seed}"
        record["checkpoint"] = str(sac.save(d, {"episodes": opts.episodes, "seed": seed}))
    return record


def run(
    opts: BenchOptions,
    out: Path | None,
    log: Callable[[str], None] = print,
    resume: bool = False,
) -> dict[str, Any]:
    """All variants x seeds, in seed-major order so that a first seed of every variant comes early.

    The JSON is rewritten after every run, so a long benchmark in the background shows how far it got.
    """
    import platform

    import torch

    scenarios, skipped = (opts.scenarios, []) if opts.scenarios is not None else default_scenarios()
    opts.scenarios = scenarios
    runs: list[dict[str, Any]] = []
    if resume and out is not None and out.exists():
        runs = json.loads(out.read_text()).get("runs", [])
    done = {(r["variant"], r["seed"]) for r in runs}
    head = {
        "benchmark": "learning",
        "episodes": opts.episodes,
        "seeds": opts.seeds,
        "trials_per_scenario": opts.trials,
        "at_episodes": opts.at,
        "variants": [v.value for v in opts.variants],
        "scenarios": [{"name": s.name, "group": s.group, "sim": dict(s.sim)} for s in scenarios],
        "skipped_objects": skipped,
        "sac": opts.sac.model_dump(),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "torch_threads": torch.get_num_threads()},
    }
    result: dict[str, Any] = {}

    def write(complete: bool) -> None:
        nonlocal result
        result = {**head, **aggregate(runs, opts.curve_bin), "complete": complete, "runs": runs}
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = out.with_name(out.name + ".tmp")
            tmp.write_text(json.dumps(result, indent=1))
            os.replace(tmp, out)

    t0 = time.perf_counter()
    for seed in range(opts.seeds):
        for v in opts.variants:
            if (v.value, seed) in done:
                continue
            log(f"training {v.value} seed {seed} ({opts.episodes} episodes)")
            runs.append(run_one(opts, v, seed, log))
            r = runs[-1]
            fin = {k: round(x["success"], 3) for k, x in r["final"].items()}
            log(f"{v.value} seed {seed}: trained in {r['train_s']:.0f} s; final {fin}")
            write(False)
    write(True)
    log(f"learning benchmark done in {time.perf_counter() - t0:.0f} s")
    return result


# ---------------------------------------------------------------- plots


def plot_heatmap(final: Mapping[str, Mapping[str, float]], path: Path, title: str) -> Path:
    """Success per variant (rows) and scenario (columns), like the paper's Fig. 6D."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = list(final)
    cols = list(dict.fromkeys(s for v in variants for s in final[v]))
    grid = np.array([[final[v].get(s, np.nan) for s in cols] for v in variants], dtype=float)
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(cols), 1.2 + 0.5 * len(variants)))
    im = ax.imshow(grid * 100, vmin=0, vmax=100, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(cols)), cols, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(variants)), variants)
    for i in range(len(variants)):
        for j in range(len(cols)):
            if not np.isnan(grid[i, j]):
                val = grid[i, j] * 100
                ax.text(j, i, f"{val:.0f}", ha="center", va="center", color="w" if val < 60 else "k", fontsize=8)
    fig.colorbar(im, ax=ax, label="success %")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_curves(curves: Mapping[str, Mapping[str, Any]], path: Path, title: str) -> Path:
    """Training success (stochastic actions, both cells) per block of episodes, like Fig. 6G."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for v, c in curves.items():
        ax.plot(c["episodes"], np.array(c["success"]) * 100, label=f"{v} ({c.get('seeds', 1)} seeds)")
    ax.set_xlabel("training episodes (both cells)")
    ax.set_ylabel("training success %")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def table(final: Mapping[str, Mapping[str, float]]) -> str:
    """A markdown table of success % per variant and scenario."""
    variants = list(final)
    cols = list(dict.fromkeys(s for v in variants for s in final[v]))
    lines = ["| variant | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    for v in variants:
        cells = [f"{final[v][s] * 100:.1f}" if s in final[v] else "" for s in cols]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
