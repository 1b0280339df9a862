"""Each scripted expert solves its skill from random SSP starts (the full 50-seed
measurement is `skillgraph-demos --check`; here a smaller seed set)."""

from __future__ import annotations

import pytest

from sim_bridge.tabletop.expert_rollout import expert_episode
from skillgraph.skill_ids import SKILL_IDS

pytestmark = pytest.mark.slow  # expert success over many seeds

SEEDS = range(1000, 1020)  # not the seeds the shipped demos use


@pytest.mark.parametrize("skill", SKILL_IDS)
def test_expert_success_rate(world, skill):
    results = [expert_episode(world, skill, seed, keep_frames=False) for seed in SEEDS]
    successes = sum(r.success for r in results)
    assert successes >= 19, f"{skill}: {successes}/20 (failed seeds {[r.seed for r in results if not r.success]})"
    # Success means the scene says so, not that the episode ran out.
    for r in results:
        if r.success:
            assert r.steps < 240
