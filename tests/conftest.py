"""Shared fixtures. One PyBullet world per test module keeps the suite fast."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def world():
    from sim_bridge.tabletop import TabletopWorld

    w = TabletopWorld()
    yield w
    w.close()
