"""Simulator speed: our tabletop world against panda-gym, measured in the same run.

    make bench-sim                       # creates .venv-bench with panda-gym 3.0.7, then runs this
    python bench/sim.py --peer-python .venv-bench/bin/python --rounds 3 --seconds 3

What is measured (each for ``--seconds`` per round, ``--rounds`` rounds interleaved
with the peer so machine noise hits both; medians reported):

* physics steps/s: ``stepSimulation`` of our scene (Panda + desk) at 240 Hz;
* control steps/s: one 30 Hz control step = pose-target validation + IK + 8 substeps;
* env steps/s: ``TabletopSkillEnv.step`` with random actions (state observations);
* gripper camera frames/s (64x64, TinyRenderer);
* real-time factor with a gripper image every 16 control steps (SAC-N-GMM's macro-step);
* peer: panda-gym ``PandaReach-v3`` and ``PandaStack-v3`` env steps/s with random
  actions and state observations (each step = 20 substeps at 500 Hz + its IK-free
  joint control), run in its own interpreter (``--peer-python``) so its pins never
  touch ours.

Ratios: our control steps/s and env steps/s over panda-gym's env steps/s, per round,
then the median. Goals (from the Foundation issue): control-step rate >= panda-gym's;
real-time factor with images >= 20. Results go to ``bench/sim.json``.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
from pathlib import Path

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path
import numpy as np

from sim_bridge.robot.panda import DOWN_QUAT_XYZW
from sim_bridge.tabletop.gym_env import TabletopSkillEnv
from sim_bridge.tabletop.layout import CONTROL_HZ
from sim_bridge.tabletop.world import SceneState, TabletopWorld
from skillgraph.sacngmm.macro_step import MACRO_STEP  # the decision period (16 control steps)

REPO = benchlib.REPO

CENTRE = np.array([0.40, 0.0, 0.22])

PEER_SCRIPT = r"""
import json, sys, time
import gymnasium as gym
import panda_gym  # noqa: F401 (registers the envs)
name, seconds = sys.argv[1], float(sys.argv[2])
env = gym.make(name)
env.reset(seed=0)
env.action_space.seed(0)
for _ in range(50):  # warm-up
    env.step(env.action_space.sample())
n, t0 = 0, time.perf_counter()
while time.perf_counter() - t0 < seconds:
    _, _, term, trunc, _ = env.step(env.action_space.sample())
    n += 1
    if term or trunc:
        env.reset()
rate = n / (time.perf_counter() - t0)
import importlib.metadata as md
print(json.dumps({"steps_per_s": rate, "panda_gym": md.version("panda-gym"), "pybullet": md.version("pybullet"),
                  "n_substeps": env.unwrapped.sim.n_substeps, "timestep": env.unwrapped.sim.timestep}))
"""


_rate = benchlib.rate


def measure_ours(world: TabletopWorld, env: TabletopSkillEnv, seconds: float) -> dict[str, float]:
    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=SceneState())
    p = world._p  # noqa: SLF001 - raw physics rate is what this line measures
    physics = _rate(p.stepSimulation, seconds)

    world.reset(CENTRE, DOWN_QUAT_XYZW, scene=SceneState())
    k = [0]

    def control_step():
        k[0] += 1
        phase = k[0] / 25.0
        world.step(CENTRE + 0.08 * np.array([np.sin(phase), np.cos(phase), 0.3 * np.sin(2 * phase)]),
                   DOWN_QUAT_XYZW, 0.0)

    control = _rate(control_step, seconds)
    camera = _rate(world.gripper_image, seconds)

    def macro_step():
        for _ in range(MACRO_STEP):
            control_step()
        world.gripper_image()

    macro = _rate(macro_step, seconds)

    env.reset(seed=0)
    env.action_space.seed(0)

    def env_step():
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()

    env_rate = _rate(env_step, seconds)
    return {
        "physics_steps_per_s": physics,
        "control_steps_per_s": control,
        "env_steps_per_s": env_rate,
        "gripper_camera_fps": camera,
        "control_steps_per_s_with_image_every_16": macro * MACRO_STEP,
        "real_time_factor_with_image_every_16": macro * MACRO_STEP / CONTROL_HZ,
        "real_time_factor_state_only": control / CONTROL_HZ,
    }


def measure_peer(python: str, env_name: str, seconds: float) -> dict:
    out = subprocess.run([python, "-c", PEER_SCRIPT, env_name, str(seconds)], capture_output=True, text=True,
                         timeout=120 + 4 * seconds, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"peer {env_name} failed (rc {out.returncode}): {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--peer-python", default=str(REPO / ".venv-bench" / "bin" / "python"),
                    help="interpreter with panda-gym installed (make bench-sim creates .venv-bench)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=3.0, help="seconds per measurement per round")
    args = ap.parse_args(argv)
    load_watch = benchlib.start()  # the machine's load before, during and after (bench/machine_load.py)
    if not Path(args.peer_python).exists():
        print(f"bench/sim.py: peer interpreter {args.peer_python} not found; run `make bench-sim`", file=sys.stderr)
        return 2

    world = TabletopWorld()
    env = TabletopSkillEnv(skill=None, max_steps=128)
    rounds = []
    for r in range(args.rounds):
        ours = measure_ours(world, env, args.seconds)
        reach = measure_peer(args.peer_python, "PandaReach-v3", args.seconds)
        stack = measure_peer(args.peer_python, "PandaStack-v3", args.seconds)
        rounds.append({"ours": ours, "panda_gym_reach": reach, "panda_gym_stack": stack})
        print(f"round {r + 1}/{args.rounds}: control {ours['control_steps_per_s']:.0f}/s, "
              f"env {ours['env_steps_per_s']:.0f}/s, RTF+image {ours['real_time_factor_with_image_every_16']:.1f}x | "
              f"panda-gym reach {reach['steps_per_s']:.0f}/s, stack {stack['steps_per_s']:.0f}/s", flush=True)
    world.close()
    env.close()

    med = benchlib.medians([r["ours"] for r in rounds])
    reach_med = statistics.median(r["panda_gym_reach"]["steps_per_s"] for r in rounds)
    stack_med = statistics.median(r["panda_gym_stack"]["steps_per_s"] for r in rounds)
    ratios = {
        "control_steps_vs_panda_gym_reach": statistics.median(
            r["ours"]["control_steps_per_s"] / r["panda_gym_reach"]["steps_per_s"] for r in rounds),
        "control_steps_vs_panda_gym_stack": statistics.median(
            r["ours"]["control_steps_per_s"] / r["panda_gym_stack"]["steps_per_s"] for r in rounds),
        "env_steps_vs_panda_gym_reach": statistics.median(
            r["ours"]["env_steps_per_s"] / r["panda_gym_reach"]["steps_per_s"] for r in rounds),
        "env_steps_vs_panda_gym_stack": statistics.median(
            r["ours"]["env_steps_per_s"] / r["panda_gym_stack"]["steps_per_s"] for r in rounds),
    }
    goals = {
        "control_steps_at_least_panda_gym_reach": ratios["control_steps_vs_panda_gym_reach"] >= 1.0,
        "real_time_factor_with_image_at_least_20": med["real_time_factor_with_image_every_16"] >= 20.0,
    }
    result = benchlib.header(__file__) | {
        "peer": {k: rounds[0]["panda_gym_reach"][k] for k in ("panda_gym", "pybullet", "n_substeps", "timestep")},
        "params": {"rounds": args.rounds, "seconds": args.seconds, "macro_step": MACRO_STEP},
        "median": med | {"panda_gym_reach_steps_per_s": reach_med, "panda_gym_stack_steps_per_s": stack_med},
        "ratios": ratios,
        "goals_met": goals,
        "rounds": rounds,
    }
    benchlib.save(result, args.out, load_watch)
    print(json.dumps({"median": result["median"], "ratios": ratios, "goals_met": result["goals_met"]}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
