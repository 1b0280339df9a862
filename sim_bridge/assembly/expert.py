"""A scripted expert for ``AssemblyEnv``: discrete actions from the state observation alone.

For the first part of its ``order`` that is not seated yet it rises to travel height, goes
over the part, descends, closes, rises, carries the part over its shaft, lowers it until the
bore is around the shaft and lets go; the ring slides down to its seat. Stateless (each action
is a function of the current observation), so a missed grasp is simply tried again. Any valid
order works (spacer before gear on each shaft, see ``parts.valid_order``):

    python -m sim_bridge.assembly.expert --episodes 100                 # shafts a, b, c
    python -m sim_bridge.assembly.expert --episodes 100 --order reverse  # c, b, a
    python -m sim_bridge.assembly.expert --episodes 1 --pictures DIR     # static camera, start and end
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import cast

import numpy as np

from sim_bridge.assembly.observation import GRASP, WIDTH, held_centred, part_states
from sim_bridge.assembly.parts import PART_NAMES, PARTS, RADIAL_CLEARANCE_M, valid_order
from sim_bridge.assembly.rewards import INTENTIONS, AssemblyRewardConfig, PartState, seated
from sim_bridge.assembly.world import GRID_ORIGIN
from skillgraph.wire.intentions import ACTIONS

FORWARD, BACKWARD, LEFT, RIGHT, UP, DOWN, OPEN, CLOSE = range(len(ACTIONS))

ORDERS: dict[str, tuple[str, ...]] = {
    "forward": ("spacer_a", "gear_a", "spacer_b", "gear_b", "spacer_c", "gear_c"),
    "reverse": ("spacer_c", "gear_c", "spacer_b", "gear_b", "spacer_a", "gear_a"),
    "spacers-first": ("spacer_a", "spacer_b", "spacer_c", "gear_a", "gear_b", "gear_c"),
}
TRAVEL_K = 3  # grasp point 10.5 cm up: a held part's bottom (9 cm) clears the shaft tops (7.5 cm)
# Let go with the grasp point 7.5 cm up: the part's bottom 6 cm up, its bore 1.5 cm down the
# shaft, so it slides down to its seat (3 cm for a gear, 5 cm for a spacer). Lower, a gear
# would land on its spacer with the hand still pressing and could wedge both (measured).
INSERT_K = 2


class AssemblyExpert:
    """Picks the next action of the assembly task from a state observation."""

    def __init__(self, order=ORDERS["forward"], step_m: float = 0.03, open_width_m: float = 0.075) -> None:
        order = tuple(order)
        if not valid_order(order):
            raise ValueError(f"{order} is not a valid assembly order: every part once, each spacer "
                             f"before the gear of its shaft")
        self.order = order
        self.step_m = float(step_m)
        self.open_width_m = float(open_width_m)
        self._cfg = AssemblyRewardConfig()

    def _toward(self, delta_xy: np.ndarray) -> int | None:
        """One horizontal move toward ``delta_xy`` (larger axis first), None once within half a cell."""
        ax = int(np.argmax(np.abs(delta_xy)))
        if abs(delta_xy[ax]) <= self.step_m / 2.0:
            return None
        if ax == 0:
            return FORWARD if delta_xy[0] > 0 else BACKWARD
        return LEFT if delta_xy[1] > 0 else RIGHT

    def _held(self, name: str, part: PartState, grasp: np.ndarray, width: float) -> bool:
        return bool(held_centred(name, part.position, grasp, width, self._cfg))

    def target(self, obs: np.ndarray) -> str | None:
        """The first part of the order that is not seated (None: all are)."""
        parts = part_states(np.asarray(obs, dtype=float))
        for name in self.order:
            if not seated(name, parts[name], self._cfg):
                return name
        return None

    def act(self, obs: np.ndarray) -> int:
        obs = np.asarray(obs, dtype=float)
        grasp, width = obs[GRASP], float(obs[WIDTH])
        k = int(round((grasp[2] - GRID_ORIGIN[2]) / self.step_m))
        parts = part_states(obs)
        name = self.target(obs)
        if name is None:  # assembled: open and stay clear
            return OPEN if width < self.open_width_m else UP
        part, spec = parts[name], PARTS[name]
        if self._held(name, part, grasp, width):
            move = self._toward(spec.shaft_xy - np.asarray(part.position)[:2])
            if move is not None:
                return UP if k < TRAVEL_K else move
            return DOWN if k > INSERT_K else OPEN
        if any(self._held(n, parts[n], grasp, width) for n in PART_NAMES if n != name):
            return OPEN  # holding the wrong part: let go (it is picked again in its turn)
        if width < self.open_width_m:
            return OPEN
        offset = float(np.linalg.norm(np.asarray(part.position)[:2] - spec.shaft_xy))
        if offset < RADIAL_CLEARANCE_M + 0.004 and part.position[2] - spec.height_m / 2.0 > spec.seat_z_m + 0.003:
            return UP  # just let go over its shaft and still sliding down: keep clear
        move = self._toward(np.asarray(part.position)[:2] - grasp[:2])
        if move is not None:
            return UP if k < TRAVEL_K else move
        grasp_k = int(round((part.position[2] - spec.height_m / 2.0) / self.step_m))
        return DOWN if k > grasp_k else CLOSE


def run_episodes(episodes: int = 100, first_seed: int = 0, max_steps: int = 300, order: str = "forward",
                 pictures: Path | None = None) -> dict:
    """Success rate, episode lengths and per-part placement of the expert over seeds ``first_seed ...``;
    with ``pictures``, the static camera's view of the first episode's start and end as PNGs there."""
    from sim_bridge.assembly.env import AssemblyEnv

    env = AssemblyEnv(max_steps=max_steps, render_mode="rgb_array")
    expert = AssemblyExpert(ORDERS[order])
    lengths, failures = [], []
    placed_at_end = {name: 0 for name in PART_NAMES}
    fired = {name: 0 for name in INTENTIONS}
    successes = steps = 0
    t0 = time.perf_counter()
    try:
        for ep in range(episodes):
            obs, info = env.reset(seed=first_seed + ep)
            if pictures is not None and ep == 0:
                start = env.render()
                assert start is not None  # render_mode "rgb_array"
                _save_png(start, pictures / f"assembly_start_seed{first_seed}.png")
            seen: set[str] = set()
            for t in range(1, max_steps + 1):
                # obs_mode "state" (the default): obs is the flat vector the expert reads
                obs, _, _, truncated, info = env.step(expert.act(cast(np.ndarray, obs)))
                steps += 1
                seen.update(n for n, r in zip(INTENTIONS, info["rewards"], strict=True) if r > 0)
                if info["success"]:
                    successes += 1
                    lengths.append(t)
                    break
                if truncated:
                    failures.append({"seed": first_seed + ep, "placed": info["placed"]})
                    break
            if pictures is not None and ep == 0:
                end = env.render()
                assert end is not None  # render_mode "rgb_array"
                _save_png(end, pictures / f"assembly_end_seed{first_seed}_{order}.png")
            for n in info["placed"]:
                placed_at_end[n] += 1
            for n in seen:
                fired[n] += 1
    finally:
        env.close()
    return {
        "episodes": episodes, "first_seed": first_seed, "order": order, "max_steps": max_steps,
        "successes": successes, "success_rate": successes / episodes,
        "mean_actions_per_success": float(np.mean(lengths)) if lengths else None,
        "max_actions_per_success": int(max(lengths)) if lengths else None,
        "placed_at_end": placed_at_end, "episodes_where_fired": fired, "failures": failures,
        "env_steps_per_s": steps / (time.perf_counter() - t0),
    }


def _save_png(image: np.ndarray, path: Path) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=300)
    ap.add_argument("--order", choices=sorted(ORDERS), default="forward",
                    help="which valid order of parts to assemble in")
    ap.add_argument("--pictures", type=Path, default=None, metavar="DIR",
                    help="save the static camera's view of the first episode's start and end here")
    ap.add_argument("--out", type=Path, default=None, help="also write the result JSON to this file")
    args = ap.parse_args(argv)
    result = run_episodes(args.episodes, args.first_seed, args.max_steps, args.order, args.pictures)
    text = json.dumps(result, indent=2)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
