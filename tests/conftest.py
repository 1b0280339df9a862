"""Shared fixtures. One PyBullet world per test module keeps the suite fast."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def world():
    from sim_bridge.tabletop.world import TabletopWorld

    w = TabletopWorld()
    yield w
    w.close()


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    """Small networks on a shared 2-core machine: one intra-op thread is ~20x faster than
    two fighting over a busy core (measured: 2.7 ms vs 67 ms per SAC update)."""
    try:
        import torch
    except ImportError:
        yield
        return
    torch.set_num_threads(1)
    yield
