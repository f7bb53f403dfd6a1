"""Fixtures of the SUMO world tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from espp_traffic.sim.world import SumoWorld


@pytest.fixture
def open_world() -> Iterator[list[SumoWorld]]:
    """Collects worlds a test opens and closes them afterwards."""
    worlds: list[SumoWorld] = []
    yield worlds
    for w in worlds:
        w.close()
