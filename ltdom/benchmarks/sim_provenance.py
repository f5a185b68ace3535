"""docs/sim-provenance.md, rendered from the provenance registry (hardware.sim.provenance) and the measured
sensitivity of its assumptions (bench/sim_sensitivity.json): ``ltdom sim provenance`` writes it, ``--check``
fails when the committed page differs from what the code renders."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hardware.sim import provenance as pv
from hardware.sim import provenance_literals as pl

PAGE = Path("docs/sim-provenance.md")
SENSITIVITY = Path("bench/sim_sensitivity.json")
GROUPS = (
    ("material", "Materials (hardware/sim/materials.py), per material and field"),
    ("stack", "Stacks (hardware/sim/stacks.py), per object and field"),
    ("module", "Module constants of the sim, its trial sequence and its sensors"),
    ("config", "Defaults of the sim's device configs"),
    ("inline", "Sensor literals inside the sim's functions"),
)


def fmt(v: Any) -> str:
    """A constant's value as the page shows it."""
    if isinstance(v, np.ndarray):
        if v.size <= 6:
            return "[" + ", ".join(f"{x:g}" for x in v.ravel()) + "]"
        return f"array {'x'.join(map(str, v.shape))}, {v.min():g} .. {v.max():g}"
    if isinstance(v, tuple | list):
        return "(" + ", ".join(fmt(x) for x in v) + ")"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def group_of(name: str) -> str:
    head = name.split(".", 1)[0]
    return head if head in ("material", "stack", "config", "inline") else "module"


def _side(d: Mapping[str, Any]) -> str:
    if not d.get("states"):
        return "no paired state"
    loss = round(100 * d["mean_regret"], 1) + 0.0  # no "-0.0"
    return f"{d['mean_steps']:.2f} ({100 * d['moved_share']:.0f} %, loss {loss:.1f} pt, {d['states']} states)"


def sensitivity_text(name: str, e: pv.Entry, value: Any, sens: Mapping[str, Any] | None) -> str:
    """The sensitivity column: measured figures at -50 % and +50 %, or why there are none."""
    if e.kind != "assumption":
        return ""
    if e.no_perturb:
        return f"not measured: {e.no_perturb}"
    if sens is None:
        return f"not measured yet ({SENSITIVITY})"
    if name in sens.get("not_measured", {}):
        return f"not measured: {sens['not_measured'][name]}"
    got = sens.get("constants", {}).get(name)
    if got is None:
        return f"not in {SENSITIVITY}"
    if "error" in got:
        return f"the perturbed sim failed: {got['error']}"
    text = f"-50 %: {_side(got['x0.5'])}; +50 %: {_side(got['x1.5'])}"
    if not pv._same(got["value"], value):
        text += f"; measured at {fmt(got['value'])}, stale"
    return text


def _row(name: str, e: pv.Entry, value: Any, sens: Mapping[str, Any] | None) -> str:
    if e.kind != "assumption":
        source = e.source
    elif e.source == pv.NO_SOURCE:
        source = f"none. Why: {e.why}"
    else:
        source = f"{e.source}. Why: {e.why}"
    if e.conflict:
        source += f". **Conflict:** {e.conflict}"
    if outside := pv.unverified(e):
        source += f". **Citation not verified against the source:** {', '.join(outside)}"
    short = name.split(".", 2)[-1] if group_of(name) in ("material", "stack") else name
    cells = [f"`{short}`", fmt(value), e.unit, e.kind, source, sensitivity_text(name, e, value, sens)]
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


_HEADER = (
    "| constant | value | unit | kind | source | oracle's cell at -50 % / +50 % |\n|---|---|---|---|---|---|"
)


def _tables(
    entries: Mapping[str, pv.Entry], values: Mapping[str, Any], sens: Mapping[str, Any] | None
) -> list[str]:
    out: list[str] = []
    for group, title in GROUPS:
        names = [n for n in entries if n in values and group_of(n) == group]
        if not names:
            continue
        out += [f"## {title}", ""]
        if group in ("material", "stack"):
            for owner in sorted({n.split(".")[1] for n in names}):
                own = sorted(n for n in names if n.split(".")[1] == owner)
                out += [f"### {owner}", "", _HEADER, *(_row(n, entries[n], values[n], sens) for n in own), ""]
        else:
            out += [_HEADER, *(_row(n, entries[n], values[n], sens) for n in sorted(names)), ""]
    return out


def _intro(entries: Mapping[str, pv.Entry], sens: Mapping[str, Any] | None) -> list[str]:
    kinds: Counter[str] = Counter(e.kind for e in entries.values())
    counts = ", ".join(f"{kinds.get(k, 0)} {k}" for k in pv.KINDS)
    lines = [
        "# Where every constant of the simulated cell comes from",
        "",
        "<!-- rendered by `ltdom sim provenance` from hardware/sim/provenance_entries.py and "
        "bench/sim_sensitivity.json; do not edit -->",
        "",
        "Every constant the simulated cell runs with, its value in the code, and its source: a table, figure or "
        "passage of the paper (**paper**), a device's specification (**datasheet**), a published measurement "
        "(**measurement**), a formula from other entries (**derivation**), or none (**assumption**, with why it "
        "has its value and how far the oracle's best grid cell moves when it changes by +/-50 %). The constants "
        "are enumerated from the code (hardware.sim.provenance): a constant without an entry fails `make test`.",
        "",
        f"{len(entries)} constants: {counts}.",
        "",
    ]
    if sens is None:
        return [*lines, f"The sensitivity has not been measured yet (`{SENSITIVITY}`).", ""]
    cfg = sens.get("config", {})
    runs = sens.get("runs") or []
    merged = (
        f" The file merges {len(runs)} runs (commits "
        + ", ".join(f"`{str(r.get('commit'))[:10]}`" for r in runs)
        + "); each constant records the commit it was measured at."
        if len(runs) > 1
        else ""
    )
    return [
        *lines,
        "**Sensitivity** (`ltdom sim provenance --sensitivity`, "
        f"[{SENSITIVITY.name}](../{SENSITIVITY})): {sens.get('method', '')} ",
        "",
        f"Measured with {cfg.get('seeds')} cells (seeds) of {cfg.get('trials')} trials per object, on "
        f"{', '.join(cfg.get('objects', []))} ({sens.get('cpu_s')} CPU s): few trials, so a figure ranks the "
        "assumptions and is no band. Each side reads: mean grid steps the oracle's cell moved (share of states "
        "where it moved one step or more, the success the old cell loses in percentage points, the paired states). A cell that "
        "moves with no loss sat on a near-tie of the success landscape." + merged,
        "",
    ]


def _ranking(
    entries: Mapping[str, pv.Entry], values: Mapping[str, Any], sens: Mapping[str, Any] | None, top: int = 25
) -> list[str]:
    """The measured assumptions whose change costs the oracle's old cell most, worst first."""
    got = (sens or {}).get("constants", {})

    def loss(n: str) -> float:
        return max(float(got[n].get(k, {}).get("mean_regret", 0.0) or 0.0) for k in ("x0.5", "x1.5"))

    names = [
        n
        for n in got
        if n in entries
        and "error" not in got[n]
        and entries[n].kind == "assumption"
        and not entries[n].no_perturb
    ]
    ranked = sorted(names, key=lambda n: (-loss(n), n))[:top]
    if not ranked:
        return []
    rows = [
        f"| `{n}` | {fmt(values[n])} | {_side(got[n]['x0.5'])} | {_side(got[n]['x1.5'])} | "
        f"{got[n]['x0.5'].get('worst_object') or ''} |"
        for n in ranked
    ]
    return [
        "## The assumptions that matter most to the oracle",
        "",
        f"The {len(ranked)} measured assumptions whose +/-50 % change costs the oracle's old cell the most success "
        "(mean grid steps moved, share of states where it moved, success the old cell loses in points, paired states):",
        "",
        "| constant | value | -50 % | +50 % | object where the cell moved most at -50 % |",
        "|---|---|---|---|---|",
        *rows,
        "",
    ]


def _conflicts(entries: Mapping[str, pv.Entry], values: Mapping[str, Any]) -> list[str]:
    rows = [f"- `{n}` ({fmt(values[n])}): {e.conflict}" for n, e in sorted(entries.items()) if e.conflict]
    if not rows:
        return []
    return ["## Conflicts with sources", "", *rows, ""]


def _literals() -> list[str]:
    found = pv.unregistered_literals()
    rows = [f"| `{r}` | {_cell(why)} |" for r, why in pl.ALLOWED.items()]
    listed = [f"- `{f}`" for f in found] or [
        "None: every number in the scanned modules is registered or allowed."
    ]
    return [
        "## Numbers in the sim's code",
        "",
        "Every numeric literal of the simulated cell's modules ("
        + ", ".join(f"`{m}`" for m in pl.SCAN_MODULES)
        + ") is either the value of a registered constant above (a module constant, a config default, a field "
        "of the material and stack tables, an inline sensor literal) or one of these non-physical numbers; "
        "hardware.sim.provenance_literals scans the syntax trees, and `ltdom sim provenance --check` (run by "
        "`make test`) fails on any other.",
        "",
        "| allowed | why it is no constant of the cell |",
        "|---|---|",
        *rows,
        "",
        "Unregistered numbers now:",
        "",
        *listed,
        "",
    ]


def _unverified(entries: Mapping[str, pv.Entry]) -> list[str]:
    marked = {n: pv.unverified(e) for n, e in entries.items()}
    marked = {n: m for n, m in marked.items() if m}
    if not marked:
        return []
    sources = sorted({s for m in marked.values() for s in m})
    return [
        "## Citations not verified against their sources",
        "",
        f"{len(marked)} entries cite a source outside the paper whose own text was not checked: "
        + "; ".join(sources)
        + ". Each such row says so (**Citation not verified against the source**); its value is as the entry "
        "states it, not confirmed. The paper's passages, sections, tables and figures the entries cite were "
        "checked against the paper's text.",
        "",
    ]


def load_sensitivity(root: Path) -> dict[str, Any] | None:
    path = root / SENSITIVITY
    return json.loads(path.read_text()) if path.exists() else None


def render(sens: Mapping[str, Any] | None) -> str:
    """The whole page for the code as it is now and the given sensitivity figures."""
    values = pv.constants()
    entries = {n: pv.resolved(e, values[n]) for n, e in pv.registry().items() if n in values}
    lines = [
        *_intro(entries, sens),
        *_ranking(entries, values, sens),
        *_conflicts(entries, values),
        *_unverified(entries),
        *_tables(entries, values, sens),
        *_literals(),
    ]
    return "\n".join(lines).rstrip() + "\n"


__all__ = ["PAGE", "SENSITIVITY", "fmt", "load_sensitivity", "render", "sensitivity_text"]
