"""Shared by the reward tests: one identity reader (the OCR models take about a second to load)."""

from __future__ import annotations

import pytest

from reward.readers import IdentityReader


@pytest.fixture(scope="session")
def reader() -> IdentityReader:
    r = IdentityReader(threads=2)
    r.warm_up()
    return r
