"""Reward service configuration."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from shared.config import StrictModel, ZenohConfig


class RewardConfig(StrictModel):
    """Everything the reward/reset service needs."""

    zenoh: ZenohConfig = Field(default_factory=ZenohConfig)
    """Zenoh session settings."""
    db_path: Path = Path("data/reward/registry.sqlite")
    """SQLite registry of stacks and where each cell's stack stands."""
    trust_reported_layers: bool = True
    """Accept the layer count a simulated cell reports (image reading replaces this for real cells)."""
