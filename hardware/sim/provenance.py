"""Where every constant of the simulated cell comes from: the provenance registry (docs/sim-provenance.md).

A simulator constant either has a source — a table, figure or passage of the paper, a device's datasheet, a
published measurement, a derivation from other entries — or it is an assumption, with why it has its value and
how far the oracle's best grid cell moves when it changes by +/-50 % (``ltdom sim provenance --sensitivity``,
bench/sim_sensitivity.json). :func:`constants` enumerates the sim's constants from the code itself (every
material's dataclass fields, every stack's, the UPPERCASE numeric module constants of the sim's modules, the
numeric defaults of the sim's device configs, and the named inline sensor literals), so a new constant without an
entry here fails the provenance test. The values are never copied here: the rendered page reads them from the
code; ``cited`` holds the value a source gives, and the test compares it with the code's.

A number written straight into the sim's code would escape that enumeration: :func:`unregistered_literals`
(hardware.sim.provenance_literals) scans the simulated cell's modules for numeric literals that are neither
registered nor on the short allow-list of non-physical numbers, and :func:`check` fails on each.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import numbers
import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, Literal, get_args

import numpy as np
from pydantic import BaseModel

from hardware.camera.base import CameraConfig
from hardware.ft.base import ForceTorqueConfig
from hardware.hand.base import HandConfig
from hardware.sim.materials import MATERIALS, Material
from hardware.sim.provenance_entries import (
    CONFIG_ENTRIES,
    INLINE,
    MATERIAL_ENTRIES,
    MATERIAL_FIELDS,
    MODULE_ENTRIES,
    NO_SOURCE,
    STACK_ENTRIES,
    STACK_FIELDS,
    Spec,
)
from hardware.sim.provenance_literals import SCAN_MODULES, Found, scan
from hardware.sim.provenance_named_entries import NAMED_ENTRIES
from hardware.sim.stacks import STACKS
from hardware.sim.world import SimConfig
from hardware.tactile.base import TactileConfig

Kind = Literal["paper", "measurement", "datasheet", "derivation", "assumption"]
KINDS: tuple[str, ...] = get_args(Kind)

SIM_MODULES = (
    *(m for m in SCAN_MODULES if m != "hardware.sim.version"),
    "hardware.tactile.base",
)
"""Modules whose UPPERCASE numeric module-level constants are constants of the simulated cell."""
SIM_CONFIGS: tuple[type[BaseModel], ...] = (
    SimConfig,
    CameraConfig,
    TactileConfig,
    ForceTorqueConfig,
    HandConfig,
)
"""Configs whose numeric defaults a simulated cell runs with."""
_UPPER = re.compile(r"[A-Z][A-Z0-9_]*")
_SKIPPED_FIELDS = {"name"}
_SKIPPED_STACK_FIELDS = {"name", "pattern", "description"}


@dataclass(frozen=True)
class Entry:
    """The provenance of one constant: what it is, where its value comes from, and what it is for."""

    name: str
    """Dotted name: material.<m>.<field>, stack.<s>.<field>, <module>.<NAME>, config.<Model>.<field>, inline.*."""
    unit: str
    kind: Kind
    source: str
    """The paper's table/figure/section and passage, the datasheet, the publication, or the formula."""
    why: str = ""
    """For an assumption: why it has this value (what it makes happen)."""
    cited: Any = None
    """The value the source gives (paper, datasheet, measurement, derivation): the code must hold it."""
    conflict: str | Callable[[Any], str] = ""
    """Where a source disagrees with the value in the code (a function of the value: empty when it agrees)."""
    target: Any = None
    """A value a source gives that the code does not hold yet: the entry is of ``target_kind`` once it does."""
    target_kind: Kind = "derivation"
    no_perturb: str = ""
    """Why the sensitivity is not measured for this assumption (empty: it is)."""


OUTSIDE_SOURCES: dict[str, str] = {
    "L515": "Intel's L515 specification",
    "ATI's Gamma": "ATI's Gamma F/T specification",
    "ISO 216": "ISO 216",
    "CGPM": "the CGPM's standard gravity",
    "Fellers": "Fellers and Norman, Pappersteknik",
    "Niskanen": "Niskanen, Paper Physics",
    "ASTM D4917": "ASTM D4917/D4918",
    "TAPPI T 815": "TAPPI T 815/T 816",
    "Johansson et al.": "Johansson et al., Tappi J. 1998",
    "Kawabata": "Kawabata, KES",
    "ISO 536": "ISO 536/ISO 534",
    "ISO 1183": "ISO 1183",
    "Contact Mechanics": "Johnson, Contact Mechanics",
    "ISO/IEC 18004": "ISO/IEC 18004",
    "OpenCV's geometric transforms": "OpenCV's documentation",
}
"""Sources outside the paper that entries cite (the text that names each -> its name on the page). None of
them was checked against the source's own text: the page marks every entry that cites one. The paper's
passages, sections, tables and figures are checked against the paper's text (tests/hardware/
test_sim_provenance.py reads ../shared/paper/ltdom-paper.tex where it is present)."""


def unverified(e: Entry) -> list[str]:
    """The outside sources an entry cites whose text nobody checked the citation against."""
    text = " ".join((e.source, e.why, e.conflict if isinstance(e.conflict, str) else ""))
    return sorted({name for key, name in OUTSIDE_SOURCES.items() if key in text})


def _numeric(v: Any) -> bool:
    if isinstance(v, np.ndarray):
        return v.dtype.kind in "fiub" and v.size > 0
    if isinstance(v, tuple | list):
        return len(v) > 0 and all(_numeric(x) for x in v)
    return isinstance(v, numbers.Number)


def _module_names(mod: ModuleType) -> list[str]:
    """UPPERCASE names assigned at the module's top level in its own source (not imported ones)."""
    tree = ast.parse(inspect.getsource(mod))
    names: list[str] = []
    for node in tree.body:
        targets: list[ast.expr] = []
        if isinstance(node, ast.Assign):
            targets = list(node.targets)
        elif isinstance(node, ast.AnnAssign):
            targets = [node.target]
        for t in targets:
            elts = t.elts if isinstance(t, ast.Tuple) else [t]
            names += [e.id for e in elts if isinstance(e, ast.Name) and _UPPER.fullmatch(e.id)]
    return names


def module_key(module: str, name: str) -> str:
    """``hardware.sim.physics``, ``REACH_MM`` -> ``sim.physics.REACH_MM``."""
    return f"{module.removeprefix('hardware.')}.{name}"


def _material_constants() -> Iterator[tuple[str, Any]]:
    for m in MATERIALS.values():
        for f in dataclasses.fields(Material):
            v = getattr(m, f.name)
            if f.name not in _SKIPPED_FIELDS and not isinstance(v, str):
                yield f"material.{m.name}.{f.name}", v


def _stack_constants() -> Iterator[tuple[str, Any]]:
    for s in STACKS.values():
        for f in dataclasses.fields(s):
            if f.name in _SKIPPED_STACK_FIELDS:
                continue
            v = getattr(s, f.name)
            if isinstance(v, Mapping):
                for size, dims in v.items():
                    yield f"stack.{s.name}.{f.name}.{size}", dims
            else:
                yield f"stack.{s.name}.{f.name}", v


def _config_constants() -> Iterator[tuple[str, Any]]:
    for model in SIM_CONFIGS:
        for name, field in model.model_fields.items():
            v = field.default
            if _numeric(v):
                yield f"config.{model.__name__}.{name}", v


def constants() -> dict[str, Any]:
    """Every constant of the simulated cell by its registry name, with its value in the code now."""
    out: dict[str, Any] = dict(_material_constants())
    out.update(_stack_constants())
    for modname in SIM_MODULES:
        mod = importlib.import_module(modname)
        for name in _module_names(mod):
            v = getattr(mod, name)
            if _numeric(v):
                out[module_key(modname, name)] = v
    out.update(_config_constants())
    out.update({i.name: i.value for i in INLINE if i.present()})
    return out


def _entry(name: str, spec: Spec) -> Entry:
    return Entry(name=name, **spec)


def registry() -> dict[str, Entry]:
    """Every entry by name: per material and field, per stack and field, per module constant and config."""
    out: dict[str, Entry] = {}
    for (mat, field), spec in MATERIAL_ENTRIES.items():
        out[f"material.{mat}.{field}"] = _entry(f"material.{mat}.{field}", spec)
    for mat in MATERIAL_FIELDS.materials:
        for field, spec in MATERIAL_FIELDS.fields.items():
            out.setdefault(f"material.{mat}.{field}", _entry(f"material.{mat}.{field}", spec))
    for key, spec in STACK_ENTRIES.items():
        out[f"stack.{key}"] = _entry(f"stack.{key}", spec)
    for stack in STACK_FIELDS.materials:
        for field, spec in STACK_FIELDS.fields.items():
            out.setdefault(f"stack.{stack}.{field}", _entry(f"stack.{stack}.{field}", spec))
    for key, spec in {**MODULE_ENTRIES, **NAMED_ENTRIES, **CONFIG_ENTRIES}.items():
        out[key] = _entry(key, spec)
    for i in INLINE:
        out[i.name] = Entry(name=i.name, **i.spec)
    return out


@dataclass(frozen=True)
class Check:
    """What is wrong with the registry against the code: each list is empty when it is complete."""

    missing: list[str]
    """Constants of the code without an entry."""
    stale: list[str]
    """Entries without a constant in the code."""
    mismatched: list[str]
    """Sourced entries whose cited value differs from the code's."""
    malformed: list[str]
    """Entries without a source, an assumption without its why, an unknown kind."""
    inline_absent: list[str]
    """Inline entries whose literal is no longer in the function named (stale, as ``stale``)."""
    literals: list[str] = dataclasses.field(default_factory=list)
    """Numbers written into the sim's code that no entry covers and no allowed rule explains
    (hardware.sim.provenance_literals)."""

    @property
    def ok(self) -> bool:
        """Complete and right: no constant without an entry, no unregistered literal, no wrong citation,
        nothing malformed. Stale entries (a constant removed from the code) are reported, not failed: they
        drop off the page."""
        return not (self.missing or self.mismatched or self.malformed or self.literals)


def resolved(e: Entry, value: Any) -> Entry:
    """The entry as the code's value makes it: a reached target makes it sourced, a missed one a conflict."""
    conflict = e.conflict(value) if callable(e.conflict) else e.conflict
    if e.target is not None:
        if _same(value, e.target):
            return dataclasses.replace(e, kind=e.target_kind, cited=e.target, conflict="", why="")
        conflict = conflict or f"the source gives {e.target:g}; the code holds {value!r}"
    return dataclasses.replace(e, conflict=conflict)


def cited_value(e: Entry) -> Any:
    """What the entry's source gives; a derivation may give it as a function of other constants."""
    return e.cited() if callable(e.cited) else e.cited


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(np.allclose(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)))
    except (ValueError, TypeError):
        return False


def _malformed(e: Entry) -> str | None:
    if e.kind not in KINDS:
        return f"{e.name}: unknown kind {e.kind!r}"
    if not e.source.strip() or not e.unit.strip():
        return f"{e.name}: no source or unit"
    if e.kind == "assumption" and not e.why.strip():
        return f"{e.name}: an assumption without its why"
    if e.kind != "assumption" and e.cited is None:
        return f"{e.name}: a {e.kind} entry without the value its source gives"
    return None


def _registered_names(module: str) -> frozenset[str]:
    """A scanned module's top-level names whose values the registry enumerates: its numeric UPPERCASE
    constants and the sim's config classes defined in it."""
    mod = importlib.import_module(module)
    names = {n for n in _module_names(mod) if _numeric(getattr(mod, n))}
    names |= {c.__name__ for c in SIM_CONFIGS if c.__module__ == module}
    return frozenset(names)


def unregistered_literals(source: Callable[[str], str] | None = None) -> list[Found]:
    """The numbers written into the sim's code that neither an entry covers nor an allowed rule explains."""
    inline = frozenset((i.module, i.function, float(i.literal)) for i in INLINE)
    return scan(_registered_names, inline, source=source)


def check(source: Callable[[str], str] | None = None) -> Check:
    """Compare the registry with the constants the code holds now, and scan the code for unnamed numbers
    (``source`` replaces a module's source text, for tests)."""
    code, reg = constants(), registry()
    mismatched = [
        f"{n}: code {code[n]!r}, source {cited_value(e)!r}"
        for n, e in reg.items()
        if n in code and e.cited is not None and not _same(code[n], cited_value(e))
    ]
    malformed = [m for m in (_malformed(e) for e in reg.values()) if m is not None]
    absent = [i.name for i in INLINE if not i.present()]
    literals = [str(f) for f in unregistered_literals(source)]
    return Check(
        sorted(set(code) - set(reg)), sorted(set(reg) - set(code)), mismatched, malformed, absent, literals
    )


def objects_with(material: str) -> list[str]:
    """The stacks (objects) that hold a layer of ``material``."""
    return [s.name for s in STACKS.values() if material in s.pattern]


def repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


__all__ = [
    "INLINE",
    "KINDS",
    "NO_SOURCE",
    "Check",
    "Entry",
    "Kind",
    "check",
    "cited_value",
    "constants",
    "module_key",
    "objects_with",
    "registry",
    "resolved",
    "unregistered_literals",
    "unverified",
]
