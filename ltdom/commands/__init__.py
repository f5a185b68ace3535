"""CLI sub-commands, one module each; heavy imports stay inside the command functions."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def write_json(result: dict[str, Any], out: Path | None, as_json: bool) -> str:
    """A benchmark's figures as JSON text: written to ``out`` when given, printed when ``as_json``."""
    text = json.dumps(result, indent=2)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    if as_json:
        print(text)
    return text
