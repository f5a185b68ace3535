"""``ltdom sim provenance``: the page of every sim constant's source, and the sensitivity of its assumptions."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def provenance(
    check: Annotated[
        bool, typer.Option("--check", help="Fail (exit 1) when the page or the registry is not current.")
    ] = False,
    page_path: Annotated[Path, typer.Option("--page", help="The page to write or check.")] = Path(
        "docs/sim-provenance.md"
    ),
    sensitivity: Annotated[
        bool,
        typer.Option(
            "--sensitivity", help="Measure how far the oracle's cell moves at +/-50 % of each assumption."
        ),
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the sensitivity figures as JSON.")] = False,
    out: Annotated[Path, typer.Option(help="Where the sensitivity figures go (with --sensitivity).")] = Path(
        "bench/sim_sensitivity.json"
    ),
    seeds: Annotated[int, typer.Option(min=1, help="Cells (seeds) per object for the sensitivity.")] = 3,
    trials: Annotated[int, typer.Option(min=1, help="Oracle trials per cell for the sensitivity.")] = 10,
    only: Annotated[
        list[str] | None,
        typer.Option(help="Measure only constants whose name starts with this (repeatable)."),
    ] = None,
    merge: Annotated[
        bool, typer.Option("--merge", help="Keep the other constants' figures of --out (re-measure a few).")
    ] = False,
) -> None:
    """Render docs/sim-provenance.md from the registry (hardware/sim/provenance_entries.py), or check it."""
    from hardware.sim import provenance as pv
    from ltdom.benchmarks.sim_provenance import load_sensitivity, render
    from ltdom.commands import REPO, write_json

    c = pv.check()
    problems = [
        *(f"no entry: {n}" for n in c.missing),
        *(f"cited value differs: {m}" for m in c.mismatched),
        *(f"malformed: {m}" for m in c.malformed),
        *(f"a number in the sim's code without an entry (name it, register it): {m}" for m in c.literals),
    ]
    if sensitivity:
        from ltdom.benchmarks.sim_sensitivity import sensitivity as measure

        result = measure(seeds=seeds, trials=trials, only=tuple(only or ()))
        if merge and out.exists():
            from ltdom.benchmarks.sim_sensitivity import merge as merged
            from ltdom.commands import stamp

            result = merged(json.loads(out.read_text()), result, stamp().get("commit"), set(pv.registry()))
        write_json(result, out, as_json)
    page = render(load_sensitivity(REPO))
    if check:
        current = page_path.read_text() if page_path.exists() else ""
        if current != page:
            problems.append(f"{page_path} is not what the registry renders: run `ltdom sim provenance`")
        for p in problems:
            typer.echo(p, err=True)
        raise typer.Exit(1 if problems else 0)
    for p in problems:
        typer.echo(p, err=True)
    for n in c.stale:
        typer.echo(f"note: an entry without a constant in the code (not on the page): {n}", err=True)
    page_path.parent.mkdir(parents=True, exist_ok=True)
    page_path.write_text(page)
    if not as_json:
        typer.echo(f"wrote {page_path}: {len(page.splitlines())} lines")
    if problems:
        raise typer.Exit(1)
