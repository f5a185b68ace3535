"""Reward service configuration."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator

from shared.config import StrictModel, ZenohConfig
from shared.keys import check_cell_id


class ResetAction(StrictModel):
    """What restores a cell's stack when it is used up."""

    kind: Literal["cell", "digital_output", "http", "command", "operator"] = "cell"
    """cell: the cell's own recycler (the reply says reset; the simulated recycler); digital_output: pulse a
    GPIO value file; http: POST to a URL; command: run a program; operator: ask a person (service log)."""
    path: Path | None = None
    """digital_output: the value file to write '1' and then '0' to (e.g. /sys/class/gpio/gpio17/value)."""
    pulse_s: float = Field(0.5, gt=0, le=60)
    """digital_output: how long the output stays high."""
    url: str | None = None
    """http: the URL that receives {"cell_id", "stack_id"} as JSON and answers 2xx when the stack is restored."""
    argv: list[str] | None = None
    """command: program and arguments; the cell and stack ids are appended; exit status 0 means restored."""
    timeout_s: float = Field(60.0, gt=0, le=3600)
    """http and command: how long the action may take before it counts as failed."""

    @model_validator(mode="after")
    def _needs(self) -> ResetAction:
        need = {"digital_output": "path", "http": "url", "command": "argv"}.get(self.kind)
        if need is not None and getattr(self, need) in (None, []):
            raise ValueError(f"a {self.kind} reset action needs {need}")
        if self.url is not None and not self.url.startswith(("http://", "https://")):
            raise ValueError(f"url {self.url!r} must start with http:// or https://")
        return self


class ReaderConfig(StrictModel):
    """How identities are read from the post-grasp image."""

    threads: int = Field(2, ge=1, le=64)
    """CPU threads of the OCR models."""
    min_confidence: float = Field(0.97, ge=0.5, le=1.0)
    """A page number is accepted at this posterior against its one-edit neighbours (QR codes are exact)."""
    layers_ahead: int = Field(4, ge=1, le=50)
    """Identities expected beyond the current top layer: a grasp that takes more is unknown, never wrong."""
    warm_up: bool = True
    """Load the OCR models at start-up rather than on the first request."""


class RewardConfig(StrictModel):
    """Everything the reward/reset service needs."""

    zenoh: ZenohConfig = Field(default_factory=ZenohConfig)
    """Zenoh session settings."""
    db_path: Path = Path("data/reward/registry.sqlite")
    """SQLite registry of stacks and where each cell's stack stands."""
    source: Literal["read", "reported"] = "read"
    """read: the reward comes from the identity read in the image (sim ground truth only as a cross-check);
    reported: trust the layer count a simulated cell reports (no reading at all)."""
    unregistered_sim_fallback: bool = True
    """A simulated cell whose stack nobody registered is judged from its reported count, with a warning,
    instead of getting an error; a real cell reports no count and always gets the error."""
    import_stacks: list[Path] = Field(default_factory=list)
    """YAML or CSV files of stacks to register at start-up (an identical stack is left as it is)."""
    reader: ReaderConfig = Field(default_factory=ReaderConfig)
    """Readers' settings."""
    reset_actions: dict[str, ResetAction] = Field(default_factory=dict)
    """Per cell id, what restores its stack; cells not listed use their own recycler."""
    reset_confirm_attempts: int = Field(3, ge=1, le=100)
    """Reset checks that fail to read the first layer before the cell is told to stop and wait for a person."""

    @field_validator("reset_actions")
    @classmethod
    def _cells(cls, v: dict[str, ResetAction]) -> dict[str, ResetAction]:
        for cid in v:
            check_cell_id(cid)
        return v
