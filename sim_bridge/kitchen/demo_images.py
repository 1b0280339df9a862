"""Gripper-camera frames of the kitchen's experts: what the SAC-N-GMM autoencoder is pretrained on.

The tabletop pretrains its refiner's autoencoder on the gripper images of graph-recorded expert
demonstrations; the kitchen's demonstration bags carry no hand camera, so the frames come from
the same experts run in process (``sim_bridge.kitchen.rollout.expert_episode``), every few steps
of each subtask from the given seeds. Seeds 100+ by default: apart from the demonstrations' (0-11),
the experts' tuning (0-19) and every evaluation's (1000+).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from sim_bridge.kitchen.rollout import expert_episode
from sim_bridge.kitchen.world import KitchenWorld
from skillgraph.skill_ids import KITCHEN_SKILLS

__all__ = ["DEMO_IMAGE_SEEDS", "expert_gripper_images"]

DEMO_IMAGE_SEEDS = range(100, 106)
EVERY = 2  # control steps between frames


def expert_gripper_images(seeds: Iterable[int] = DEMO_IMAGE_SEEDS, every: int = EVERY) -> np.ndarray:
    """The hand camera's frames (N, 64, 64, 3) uint8 of every expert from each seed's start."""
    frames: list[np.ndarray] = []

    def grab(world: KitchenWorld) -> None:
        if world.control_steps % every == 0:
            frames.append(world.gripper_image())

    with KitchenWorld() as world:
        for seed in seeds:
            for info in KITCHEN_SKILLS.skills:
                expert_episode(world, info.skill_id, seed, on_step=grab)
    if not frames:
        raise ValueError("no expert frames: give at least one seed")
    return np.stack(frames)
