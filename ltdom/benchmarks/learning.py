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
import multiprocessing as mp
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch
import yaml
from pydantic import BaseModel, ValidationError

from hardware.factory import CellConfig
from hardware.sim.materials import MATERIALS
from hardware.sim.stacks import STACKS
from hardware.sim.trials import SimTrials
from hardware.sim.version import SIM_VERSION
from hardware.sim.world import SimConfig
from learner.trainer import DualSAC
from ltdom.commands import stamp, write_json
from shared.config import ConfigError, SACConfig
from shared.messages import Episode, Mode, Observation, PolicyParams
from shared.networks import Variant, parse_variant
from shared.policy import DualPolicy
from shared.spaces import Selection

M = TypeVar("M", bound=BaseModel)

TRAIN_OBJECTS = ("book", "winter_fabric")
"""The paper's two training environments: a printer-paper book and a winter-fabric booklet (Results)."""
EVAL_SEED_OFFSET = 10_000
"""Evaluation cells are seeded apart from training cells so that no stack is seen twice."""
SAC_BEFORE_FIELD = {"encoder_lr_scale": 1.0}
"""What a JSON made before a SACConfig field existed ran with; a missing key must not read as today's default."""


# ---------------------------------------------------------------- scenarios


@dataclass(frozen=True)
class Scenario:
    """One evaluation condition: a simulated cell's settings plus a label and a group for the tables."""

    name: str
    sim: Mapping[str, Any]
    group: str = "custom"

    @property
    def material(self) -> str:
        """The object (a stack name of the sim)."""
        return str(self.sim.get("material", "book"))


#: The paper's test objects (Fig. 4, Fig. 6D) by the sim's object names (hardware.sim.stacks.STACKS).
PAPER_OBJECTS: tuple[tuple[str, str], ...] = (
    ("book", "train"),  # printer-paper book
    ("winter_fabric", "train"),  # winter suit fabric booklet
    ("printer_paper", "unseen"),  # loose printer-paper sheets (emptying a paper box)
    ("coated_paper", "unseen"),
    ("plastic_paper", "unseen"),
    ("summer_fabric", "unseen"),
    ("towel", "unseen"),  # hotel towels
    ("tshirt", "unseen"),
    ("hybrid_fabric", "hybrid"),  # fabric swatches with paper spec sheets
    ("pancakes", "hybrid"),  # pancake wraps with baking paper
)
PAPER_TILTS = (30.0, 60.0)
SIZE_OBJECTS = ("book", "towel", "tshirt")  # the size table: printer paper A6/A2, towels, T-shirts
SIZES = ("small", "large")  # next to the default medium


def known_objects() -> set[str]:

    return set(STACKS)


def default_scenarios(objects: Iterable[str] | None = None) -> tuple[list[Scenario], list[str]]:
    """The paper's evaluation grid restricted to the objects the sim knows; returns (scenarios, skipped)."""
    known = set(objects) if objects is not None else known_objects()
    out: list[Scenario] = []
    skipped: list[str] = []
    for name, group in PAPER_OBJECTS:
        if name in known:
            out.append(Scenario(name, {"material": name}, group))
        else:
            skipped.append(name)
    for m in TRAIN_OBJECTS:
        if m in known:
            for tilt in PAPER_TILTS:
                out.append(
                    Scenario(f"{m}@tilt{int(tilt)}", {"material": m, "tilt_deg": tilt}, f"tilt{int(tilt)}")
                )
    for m in SIZE_OBJECTS:
        if m in known:
            for size in SIZES:
                out.append(Scenario(f"{m}@{size}", {"material": m, "size": size}, "size"))
    return out, skipped


def _tuples(v: Any) -> Any:
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def _register(kind: str, registry: dict[str, Any], spec: Mapping[str, Any], default_base: str) -> list[str]:
    added = []
    for name, fields in spec.items():
        if not isinstance(fields, Mapping):
            raise ConfigError(f"{kind}.{name}: expected a mapping")
        fields = {k: _tuples(v) for k, v in fields.items()}
        base = str(fields.pop("base", default_base))
        if base not in registry:
            raise ConfigError(f"{kind}.{name}.base: unknown {base!r}; known: {', '.join(registry)}")
        known_fields = {f.name for f in dataclasses.fields(registry[base])} - {"name"}
        bad = sorted(set(fields) - known_fields)
        if bad:
            raise ConfigError(f"{kind}.{name}: unknown fields {bad}; known: {sorted(known_fields)}")
        try:
            registry[str(name)] = dataclasses.replace(registry[base], name=str(name), **fields)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{kind}.{name}: {exc}") from None
        added.append(str(name))
    return added


def register_objects(materials: Mapping[str, Any], stacks: Mapping[str, Any]) -> list[str]:
    """Add a scenario file's materials and objects to the sim: each is a known ``base`` with fields changed.

    A new material needs an object to appear in: a stack whose ``pattern`` lists material names.
    """

    added = _register("materials", MATERIALS, materials, "printer_paper")
    added += _register("stacks", STACKS, stacks, "book")
    for name in stacks:
        missing = [m for m in STACKS[str(name)].pattern if m not in MATERIALS]
        if missing:
            raise ConfigError(f"stacks.{name}.pattern: unknown materials {missing}")
    return added


def load_scenarios(path: Path) -> list[Scenario]:
    """Read a scenario file: optional ``materials`` and ``stacks`` (new objects) and a list of ``scenarios``.

    Each scenario has a ``name``, a ``material`` (the object: a stack name), optional ``tilt_deg``, ``group``
    and ``sim`` (any other SimConfig field: size, stack_layers, wear, ...). Errors are one line naming the entry.
    """
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read scenario file {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"scenario file {path} is not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(doc, Mapping) or not isinstance(doc.get("scenarios"), list) or not doc["scenarios"]:
        raise ConfigError(f"scenario file {path} needs a non-empty 'scenarios' list")
    extra = set(doc) - {"materials", "stacks", "scenarios"}
    if extra:
        raise ConfigError(f"scenario file {path}: unknown top-level keys {sorted(extra)}")
    register_objects(doc.get("materials") or {}, doc.get("stacks") or {})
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

    try:
        sim = SimConfig.model_validate({**scn.sim, "seed": seed})
    except ValidationError as exc:
        raise ConfigError(
            "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        ) from None
    return CellConfig(sim=sim)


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


class UniformPolicy:
    """The random baseline: uniform raw outputs in [-1, 1] for both loops, whatever the mode."""

    variant = Variant.OURS
    version = 0

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, loop: str, obs: Observation, deterministic: bool) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 1 if loop == "outer" else 4).astype(np.float32)


Acting = DualPolicy | UniformPolicy


class SimCell:
    """One simulated cell of a scenario, running the cell's trial sequence (hardware.trial) with its fast camera.

    The reward is the layers the simulated hand holds (1 is a success); the stack is recycled when it runs out.
    A sensorless policy (PB) skips the slip motion and starts from the pre-measured height.
    """

    def __init__(self, scn: Scenario, seed: int, cell_id: str) -> None:
        self.scenario = scn
        self.trials = SimTrials(cell_config(scn, seed).sim, cell_id=cell_id)

    def close(self) -> None:
        self.trials.close()

    def __enter__(self) -> SimCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def layer_material(self) -> str:
        w = self.trials.world
        return str(w.layers.material[min(w.layer_index, w.n_layers - 1)].name)

    def trial(self, policy: Acting, mode: Mode) -> tuple[Episode, str]:
        """One trial; returns the episode (reward = exactly one layer) and the top layer's material."""
        material = self.layer_material()
        return self.trials.trial(policy, mode).episode, material


def run_trials(
    cell: SimCell,
    policy: Acting,
    n: int,
    mode: Mode,
    tally: Tally,
    on_episode: Callable[[Episode], None] | None = None,
) -> None:
    """``n`` trials on ``cell``, counted into ``tally``; ``on_episode`` sees every episode."""
    for _ in range(n):
        ep, material = cell.trial(policy, mode)
        tally.add(ep.layers_lifted, ep.selection, material)
        if on_episode is not None:
            on_episode(ep)


def evaluate(
    policy: Acting, scenarios: Sequence[Scenario], trials: int, seed: int
) -> dict[str, dict[str, Any]]:
    """Deterministic (eval-mode) success of ``policy`` on each scenario, ``trials`` trials each."""
    out: dict[str, dict[str, Any]] = {}
    for k, scn in enumerate(scenarios):
        tally = Tally()
        with SimCell(scn, EVAL_SEED_OFFSET + 97 * seed + k, "eval") as cell:
            run_trials(cell, policy, trials, Mode.EVAL, tally)
        out[scn.name] = {"group": scn.group, "object": scn.material, **tally.summary()}
    return out


# ---------------------------------------------------------------- training


@dataclass
class Curve:
    """Per-episode training outcomes, in the order the learner stored them."""

    material: list[str] = field(default_factory=list)
    reward: list[float] = field(default_factory=list)
    coarse: list[int] = field(default_factory=list)

    def binned(self, width: int) -> dict[str, Any]:
        """Success and coarse share per block of ``width`` episodes, overall and per object."""
        out: dict[str, Any] = {"episodes": [], "success": [], "coarse_share": [], "by_object": {}}
        mats = sorted(set(self.material))
        for m in mats:
            out["by_object"][m] = []
        for start in range(0, len(self.reward), width):
            end = min(start + width, len(self.reward))
            r = self.reward[start:end]
            out["episodes"].append(end)
            out["success"].append(float(np.mean(r)))
            out["coarse_share"].append(float(np.mean(self.coarse[start:end])))
            for m in mats:
                rm = [x for x, mm in zip(r, self.material[start:end], strict=True) if mm == m]
                out["by_object"][m].append(float(np.mean(rm)) if rm else None)
        return out


def publish(sac: Any, version: int, policies: Sequence[DualPolicy]) -> None:
    """What the learner does every ``publish_every_updates``: actor weights as PolicyParams to each cell."""
    params = PolicyParams.build(
        version,
        sac.actor_arrays(),
        variant=policies[0].wire_variant,
        updates=sac.updates,
        created_at=time.time(),
    )
    for p in policies:
        p.load(params)


def train_variant(
    variant: str | Variant,
    seed: int,
    episodes: int,
    *,
    sac_cfg: SACConfig | None = None,
    objects: Sequence[str] = TRAIN_OBJECTS,
    publish_every_updates: int = 15,
    eval_at: Sequence[int] = (),
    on_eval: Callable[[int, DualPolicy], None] | None = None,
    progress: Callable[[int, float], None] | None = None,
    sim_overrides: Mapping[str, Any] | None = None,
) -> tuple[Any, Curve, float]:
    """Train a fresh learner on one cell per object, episodes interleaved; returns (learner, curve, seconds).

    ``on_eval(episodes_done, policy)`` is called with an actor-side copy of the current policy at each
    count in ``eval_at``.
    """

    v = parse_variant(variant)
    cfg = (sac_cfg or SACConfig()).model_copy(update={"seed": seed})
    sac = DualSAC(cfg, v)
    cells = [
        SimCell(Scenario(m, {"material": m, **(sim_overrides or {})}), seed, f"c{i}")
        for i, m in enumerate(objects)
    ]
    actors = [DualPolicy(cfg, seed=1000 * seed + i + 1, variant=v) for i in range(len(cells))]
    version = 0
    publish(sac, version, actors)
    published_at = 0
    curve = Curve()
    t0 = time.perf_counter()
    pending = sorted(set(eval_at))
    try:
        for e in range(episodes):
            i = e % len(cells)
            ep, _ = cells[i].trial(actors[i], Mode.TRAIN)
            reward = float(ep.reward or 0.0)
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
            c.close()
    return sac, curve, time.perf_counter() - t0


def snapshot(sac: Any, cfg: SACConfig, variant: Variant) -> DualPolicy:
    """An actor-side copy of the learner's current policy, as a cell would load it."""
    p = DualPolicy(cfg, seed=0, variant=variant)
    p.load(
        PolicyParams.build(0, sac.actor_arrays(), variant=p.wire_variant, updates=sac.updates, created_at=0.0)
    )
    return p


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
    scenario_file: Path | None = None
    checkpoint_dir: Path | None = None
    sac: SACConfig = field(default_factory=SACConfig)


def model_settings(model: type[M], pairs: Sequence[str], flag: str) -> tuple[M, list[str]]:
    """``model`` from ``KEY=VALUE`` strings (values read as YAML scalars) and the keys given; a bad one is a
    ValueError that names ``flag``."""

    values: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{flag} {pair!r}: expected KEY=VALUE")
        if key.strip() not in model.model_fields:
            raise ValueError(f"{flag} {pair!r}: {model.__name__} has no field {key.strip()!r}")
        values[key.strip()] = yaml.safe_load(raw)
    try:
        return model(**values), list(values)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(x) for x in first["loc"])
        raise ValueError(f"{flag} {where}: {first['msg']}") from None


def sac_settings(pairs: Sequence[str]) -> SACConfig:
    """``SACConfig`` from ``KEY=VALUE`` strings (values read as YAML scalars); a bad one is a ValueError."""
    return model_settings(SACConfig, pairs, "--sac")[0]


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
            v: {s: {k: float(np.mean(x)) for k, x in d.items()} for s, d in sc.items()}
            for v, sc in fails.items()
        },
        "curves": curves,
        "curve_bin": curve_bin,
    }


def run_one(opts: BenchOptions, variant: Variant, seed: int, log: Callable[[str], None]) -> dict[str, Any]:
    """Train one variant with one seed, evaluate at ``opts.at`` and at the end."""
    scenarios = opts.scenarios if opts.scenarios is not None else default_scenarios()[0]
    record: dict[str, Any] = {
        "variant": variant.value,
        "seed": seed,
        "episodes": opts.episodes,
        "sim_version": SIM_VERSION,
        "commit": stamp()["commit"],
    }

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
        meta = {"episodes": opts.episodes, "seed": seed, "curve": record["curve"]}
        record["checkpoint"] = str(sac.save(d, meta))
    return record


def _worker(opts: BenchOptions, variant: Variant, seed: int) -> dict[str, Any]:
    """One run in a fresh process: one torch thread; a scenario file's objects registered again."""

    torch.set_num_threads(1)
    if opts.scenario_file is not None:
        opts.scenarios = load_scenarios(opts.scenario_file)
    return run_one(opts, variant, seed, lambda m: print(m, file=sys.stderr, flush=True))


def run(
    opts: BenchOptions,
    out: Path | None,
    log: Callable[[str], None] = print,
    resume: bool = False,
    jobs: int = 1,
) -> dict[str, Any]:
    """All variants x seeds, in seed-major order so that a first seed of every variant comes early.

    With ``jobs`` > 1 the runs go to that many processes (one torch thread each).

    The JSON is rewritten after every run, so a long benchmark in the background shows how far it got.
    """
    scenarios, skipped = (opts.scenarios, []) if opts.scenarios is not None else default_scenarios()
    opts.scenarios = scenarios
    runs = _previous_runs(opts, out) if resume else []
    done = {(r["variant"], r["seed"]) for r in runs}
    head = _head(opts, scenarios, skipped)
    result: dict[str, Any] = {}

    def write(complete: bool) -> None:
        nonlocal result
        result = {**head, **aggregate(runs, opts.curve_bin), "complete": complete, "runs": runs}
        result["targets"] = targets(result)
        if out is not None:
            config = {k: v for k, v in head.items() if k not in ("machine", "random")}
            write_json(result, out, False, config=config, indent=1)

    def finished(r: dict[str, Any]) -> None:
        runs.append(r)
        fin = {k: round(x["success"], 3) for k, x in r["final"].items()}
        log(f"{r['variant']} seed {r['seed']}: trained in {r['train_s']:.0f} s; final {fin}")
        write(False)

    t0 = time.perf_counter()
    todo = [(v, seed) for seed in range(opts.seeds) for v in opts.variants if (v.value, seed) not in done]
    if jobs <= 1:
        for v, seed in todo:
            log(f"training {v.value} seed {seed} ({opts.episodes} episodes)")
            finished(run_one(opts, v, seed, log))
    else:
        log(f"{len(todo)} runs on {jobs} processes")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(_worker, opts, v, seed) for v, seed in todo]
            for f in as_completed(futures):
                finished(f.result())
    write(True)
    log(f"learning benchmark done in {time.perf_counter() - t0:.0f} s")
    return result


def _previous_runs(opts: BenchOptions, out: Path | None) -> list[dict[str, Any]]:
    """The runs an earlier, interrupted benchmark with the same SAC settings already wrote to ``out``."""
    if out is None or not out.exists():
        return []
    previous = json.loads(out.read_text())
    stored = SACConfig.model_validate({**SAC_BEFORE_FIELD, **previous.get("sac", {})}).model_dump()
    if stored != opts.sac.model_dump():
        raise ValueError(f"{out} was made with other SAC settings; resume with the same --sac or a new --out")
    runs: list[dict[str, Any]] = previous.get("runs", [])
    made_on = (previous.get("stamp") or {}).get("sim_version")
    for r in runs:
        sim = r.get("sim_version", made_on)
        if sim != SIM_VERSION:
            raise ValueError(
                f"{out}: {r['variant']} seed {r['seed']} ran on sim calibration {sim}, this sim is "
                f"{SIM_VERSION}; a benchmark does not mix calibrations: use a new --out"
            )
    same = {"episodes": opts.episodes, "trials_per_scenario": opts.trials, "at_episodes": opts.at}
    differ = [f"{k} {previous.get(k)} (now {v})" for k, v in same.items() if previous.get(k) != v]
    if differ:
        raise ValueError(
            f"{out} was made with other {', '.join(differ)}; resume with the same or a new --out"
        )
    return runs


def _head(opts: BenchOptions, scenarios: Sequence[Scenario], skipped: list[str]) -> dict[str, Any]:
    """What the benchmark ran with, and the random policy's success on every scenario (the floor)."""
    head: dict[str, Any] = {
        "benchmark": "learning",
        "episodes": opts.episodes,
        "seeds": opts.seeds,
        "trials_per_scenario": opts.trials,
        "at_episodes": opts.at,
        "variants": [v.value for v in opts.variants],
        "scenarios": [{"name": s.name, "group": s.group, "sim": dict(s.sim)} for s in scenarios],
        "skipped_objects": skipped,
        "sac": opts.sac.model_dump(),
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
        },
    }
    if opts.trials > 0:
        rnd = evaluate(UniformPolicy(0), scenarios, opts.trials, seed=0)
        head["random"] = {k: v["success"] for k, v in rnd.items()}
    return head


# ---------------------------------------------------------------- plots


def plot_heatmap(final: Mapping[str, Mapping[str, float]], path: Path, title: str) -> Path:
    """Success per variant (rows) and scenario (columns), like the paper's Fig. 6D."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = list(final)
    cols = list(dict.fromkeys(s for v in variants for s in final[v]))
    grid = np.array([[final[v].get(s, np.nan) for s in cols] for v in variants], dtype=float)
    fig, ax = plt.subplots(figsize=(2.0 + 0.62 * len(cols), 2.0 + 0.45 * len(variants)))
    im = ax.imshow(grid * 100, vmin=0, vmax=100, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(cols)), cols, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(variants)), variants)
    for i in range(len(variants)):
        for j in range(len(cols)):
            if not np.isnan(grid[i, j]):
                val = grid[i, j] * 100
                ax.text(
                    j, i, f"{val:.0f}", ha="center", va="center", color="w" if val < 60 else "k", fontsize=8
                )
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


# ---------------------------------------------------------------- the report

UNSEEN_OBJECTS = ("coated_paper", "plastic_paper", "towel", "tshirt", "summer_fabric")
"""The paper's unseen objects (Fig. 4): coated and plastic paper, hotel towel, T-shirt, summer fabric."""
TILT_SCENARIOS = ("book@tilt30", "winter_fabric@tilt30")
COARSE_SHARE_MARGIN = 0.10
"""Table S5's paper-over-fabric lead in coarse selections that counts: the paper has 31 points, and a
share from a few hundred deterministic trials moves by a few points between seeds."""


def _mean(doc: Mapping[str, Any], key: str, variant: str, objects: Sequence[str]) -> float | None:
    row = doc.get(key, {}).get(variant)
    if not row or any(o not in row for o in objects):
        return None
    return float(np.mean([row[o] for o in objects]))


def targets(doc: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The benchmark's target comparisons on a ``bench learning`` JSON: target, measured, met.

    Comparisons between variants average the training and unseen objects; a target whose variants or
    scenarios are missing from the JSON is left out.
    """
    rows: list[dict[str, Any]] = []

    def add(target: str, measured: str, met: bool) -> None:
        rows.append({"target": target, "measured": measured, "met": bool(met)})

    final = doc.get("final", {})
    ours = final.get("ours")
    if not ours or any(o not in ours for o in TRAIN_OBJECTS):
        return rows
    book, fabric = ours["book"], ours["winter_fabric"]
    add(
        "ours >= 90 % on printer paper (book) and winter fabric",
        f"{book * 100:.1f} % / {fabric * 100:.1f} %",
        book >= 0.9 and fabric >= 0.9,
    )
    train = float(np.mean([book, fabric]))
    for o in (*UNSEEN_OBJECTS, *TILT_SCENARIOS):
        if o in ours:
            add(
                f"ours on {o} within 15 points of its training-object mean ({train * 100:.1f} %)",
                f"{ours[o] * 100:.1f} %",
                ours[o] >= train - 0.15,
            )
    objs = (*TRAIN_OBJECTS, *UNSEEN_OBJECTS)
    a600, sl600 = _mean(doc, "at_600", "ours", objs), _mean(doc, "at_600", "SL", objs)
    if a600 is not None and sl600 is not None:
        add(
            "ours beats SL by >= 10 points after 600 episodes (training + unseen objects)",
            f"{a600 * 100:.1f} vs {sl600 * 100:.1f}",
            a600 - sl600 >= 0.10,
        )
    a, ov = _mean(doc, "final", "ours", objs), _mean(doc, "final", "OV", objs)
    if a is not None and ov is not None:
        add("ours beats OV by >= 15 points at the end", f"{a * 100:.1f} vs {ov * 100:.1f}", a - ov >= 0.15)
        for v in ("NT", "NF"):
            x = _mean(doc, "final", v, objs)
            if x is not None:
                add(
                    f"{v} between OV and ours",
                    f"{ov * 100:.1f} <= {x * 100:.1f} <= {a * 100:.1f}",
                    ov <= x <= a,
                )
    na = _mean(doc, "final", "NA", objs)
    if a is not None and na is not None:
        add("NA below ours", f"{na * 100:.1f} vs {a * 100:.1f}", na < a)
    share = doc.get("coarse_share", {}).get("ours", {})
    if "printer_paper" in share and "winter_fabric" in share:
        p, f = share["printer_paper"], share["winter_fabric"]
        add(
            "the outer loop picks coarse more often on paper than on fabric, by at least "
            f"{COARSE_SHARE_MARGIN * 100:.0f} points (paper: 44 % vs 13 %)",
            f"{p * 100:.1f} % vs {f * 100:.1f} %",
            p - f >= COARSE_SHARE_MARGIN,
        )
    return rows


REPORT_COLUMNS = (
    *TRAIN_OBJECTS,
    "printer_paper",
    "coated_paper",
    "plastic_paper",
    "summer_fabric",
    "towel",
    "tshirt",
    "hybrid_fabric",
    "pancakes",
    "book@tilt30",
    "winter_fabric@tilt30",
    "book@tilt60",
    "winter_fabric@tilt60",
    "book@small",
    "book@large",
    "towel@small",
    "towel@large",
    "tshirt@small",
    "tshirt@large",
)
REPORT_MATERIALS = (
    "printer_paper",
    "winter_fabric",
    "coated_paper",
    "plastic_paper",
    "summer_fabric",
    "hotel_towel",
    "cloth",
)


def report_markdown(doc: Mapping[str, Any], random_success: Mapping[str, float] | None = None) -> str:
    """The tables of docs/results.md from a ``bench learning`` JSON (and the random policy's success)."""
    runs = doc.get("runs", [])
    final = doc.get("final", {})
    order = list(dict.fromkeys(v for v in (*doc.get("variants", []), *final) if v in final))
    present = {c for v in order for c in final[v]}
    cols = [c for c in REPORT_COLUMNS if c in present] + sorted(present - set(REPORT_COLUMNS))

    def pct(x: float | None) -> str:
        return "" if x is None else f"{x * 100:.0f}"

    def success(key: str, title: str) -> list[str]:
        short = [c.replace("winter_fabric", "w_fabric").replace("printer_paper", "p_paper") for c in cols]
        out = [f"**{title}** (success %, mean over the seeds listed)", ""]
        out += ["| variant | seeds | " + " | ".join(short) + " |", "|---|---|" + "---:|" * len(cols)]
        for v in order:
            if v not in doc.get(key, {}):
                continue
            seeds = sorted(r["seed"] for r in runs if r["variant"] == v and (key == "final" or "at" in r))
            row = doc[key][v]
            out.append(
                f"| {v} | {','.join(map(str, seeds))} | " + " | ".join(pct(row.get(c)) for c in cols) + " |"
            )
        if random_success is not None:
            out.append("| random | - | " + " | ".join(pct(random_success.get(c)) for c in cols) + " |")
        return out

    if random_success is None:
        random_success = doc.get("random")
    lines = [*success("final", f"After {doc.get('episodes')} episodes"), ""]
    lines += [*success("at_600", f"After {doc.get('at_episodes', 600)} episodes"), ""]
    fail_cols = [c for c in (*TRAIN_OBJECTS, *UNSEEN_OBJECTS) if c in present]
    lines += [f"**Failure kinds after {doc.get('episodes')} episodes** (0 layers / 2+ layers, %)", ""]
    lines += ["| variant | " + " | ".join(fail_cols) + " |", "|---|" + "---:|" * len(fail_cols)]
    for v in order:
        f = doc.get("failures", {}).get(v, {})
        cells = [f"{pct(f[c]['zero'])} / {pct(f[c]['multi'])}" if c in f else "" for c in fail_cols]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    lines += ["", "**Share of coarse selections** (deterministic evaluation, by layer material, %)", ""]
    lines += ["| variant | " + " | ".join(REPORT_MATERIALS) + " |", "|---|" + "---:|" * len(REPORT_MATERIALS)]
    for v in order:
        c = doc.get("coarse_share", {}).get(v, {})
        lines.append(f"| {v} | " + " | ".join(pct(c.get(m)) for m in REPORT_MATERIALS) + " |")
    lines += ["", "**Against the benchmark's targets**", "", "| target | measured | met |", "|---|---|---|"]
    for t in targets(doc):
        lines.append(f"| {t['target']} | {t['measured']} | {'yes' if t['met'] else '**no**'} |")
    done: dict[str, list[int]] = {}
    for r in runs:
        done.setdefault(r["variant"], []).append(r["seed"])
    lines += ["", "Runs done: " + ", ".join(f"{v} seeds {sorted(s)}" for v, s in done.items())]
    lines[-1] += f"; complete: {doc.get('complete')}."
    return "\n".join(lines)
