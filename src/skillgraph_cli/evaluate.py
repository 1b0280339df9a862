"""``skillgraph-eval``: evaluate skills in the tabletop world, per skill and per task.

    skillgraph-eval --policy n-gmm                         # the paper's protocol, both cores
    skillgraph-eval --policy n-gmm --skill-trials 20 --task-trials 10 --out recordings/eval/quick
    skillgraph-eval --policy n-gmm --tasks ABCD "AB'C'D"   # any task strings

Per skill: success rate over ``--skill-trials`` random SSP starts with the scene in the
skill's precondition. Per task (default: the paper's 8 four-skill tasks): the number of
skills completed in order before the first failure, over ``--task-trials`` trials for
each of ``--seeds`` (the paper: 50 trials x 2 seeds); the mean over all trials and the
standard deviation of the per-seed means are reported. Results: ``results.json``,
``tasks.png`` and ``skills.png`` in ``--out``.

    skillgraph-eval --policy sac-n-gmm --agents policies/sac_n_gmm/agent
    skillgraph-eval --policy sac-n-gmm --agents A0 A1 --no-quaternion --out recordings/eval/ablation
    skillgraph-eval --compare recordings/eval/n-gmm recordings/eval/sac-n-gmm --out recordings/eval/compare
    skillgraph-eval --transitions --policy n-gmm --transition-trials 20 --entry never
    skillgraph-eval --transitions --pairs "A>D" "C>B" --policy sac-n-gmm --agents policies/sac_n_gmm/agent

Policies: ``n-gmm`` runs the raw GMM skills (no refinement): the baseline. ``sac-n-gmm``
runs them refined every 16 control steps by a trained agent (``--agents``: one folder per
training seed; seed set i uses agent i mod the number of agents, so the default ``--seeds 100
101`` with two agents is the paper's "50 trials x 2 training seeds"); ``n-sac-gmm`` the same with
one agent per skill. Seed sets 0-8 are tuning sets, 45 the validation set, 100 and 101 (the
default) the reporting sets. Every skill that starts outside the SSP box makes its entry move
first (``--entry``, ``skillgraph.skills.entry``), inside its ``--max-steps``.

Transitions (``--transitions``, instead of the per-skill and per-task evaluation): for each
ordered pair (X, Y) of two skills (default all 42; ``--pairs "A>D" ...``), Y's success rate
when Y starts where X, run unrefined from a seeded SSP start, left the world (the other
articulations random, as in the tasks), over ``--transition-trials`` starts per seed set;
starts where X failed or Y's precondition does not hold are counted apart, never as
failures. The scripted expert for Y runs on the same starts: the ceiling. Results:
``transitions.json`` and the heatmap ``transitions.png`` in ``--out``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import os
import statistics
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

from tqdm import tqdm

from policies import SKILLS_DIR
from sim_bridge.tabletop.expert_rollout import MAX_EXPERT_STEPS
from sim_bridge.tabletop.skill_rollout import SKILL_STEP_LIMIT, RefinerHook, run_task, skill_success_rate
from sim_bridge.tabletop.skills import ENTRY, SSP_REGION
from sim_bridge.tabletop.transition_trials import (
    SAME_START_TOL,
    pair_key,
    parse_pair,
    run_transition_trial,
    summarize_pairs,
)
from sim_bridge.tabletop.transitions import TRANSITION_PAIRS
from sim_bridge.tabletop.world import TabletopWorld
from skillgraph.errors import SkillgraphError
from skillgraph.plots import plot_skills, plot_tasks, plot_transitions
from skillgraph.sacngmm.policies import load_policy
from skillgraph.scale.engines import check_engine, job_pool
from skillgraph.seeding import versions
from skillgraph.skill_ids import EVAL_TASKS, SKILLS, parse_task
from skillgraph.skills.entry import ENTRY_MODES
from skillgraph.skills.refinement import rotation_free_mask
from skillgraph.skills.skill_file import load_skills  # noqa: F401 - also imported from here by callers
from skillgraph_cli.engine_args import add_engine_arguments

log = logging.getLogger("skillgraph.eval")

POLICIES = ("n-gmm", "sac-n-gmm", "n-sac-gmm")
# Seed sets, named once (docs/tabletop.md, "Seeds"): a set s means task seeds 20000 + 1000 s,
# transition seeds 30000 + 1000 s and, for its first set, per-skill seeds 10000 + 1000 s.
TUNING_SEED_SETS = tuple(range(9))  # 0-8: looked at while choosing skills, recipes and entry moves
VALIDATION_SEED_SET = 45  # checkpoint choice and early stopping; never reported (clear of EXAMPLE_SEED_BASE)
REPORTING_SEED_SETS = (100, 101)  # the default: never used to fit, train, tune or choose
SKILL_SEED_BASE = 10_000  # held out: demos use 0-7, tests 1000-1019
TASK_SEED_BASE = 20_000
EXAMPLE_SEED_BASE = 70_000  # --record-examples: graph runs, apart from every evaluation seed
TASK_SEED_STRIDE = 1_000
TRANSITION_SEED_BASE = 30_000  # + seed set * TASK_SEED_STRIDE: disjoint from skill, task and demo seeds
POLICY_RATE_FLOOR = 0.80  # the printed table lists the pairs below these rates
EXPERT_RATE_FLOOR = 0.95

_worker: dict = {}


def _init_worker(skills_dir: str, max_steps: int, agents: list[str], no_quaternion: bool, entry: str) -> None:
    # force: a forked worker inherits main()'s WARNING handler, and every clamped pose target
    # of a skill pushing the table would be printed through the progress bar.
    logging.basicConfig(level=logging.ERROR, force=True)
    import torch

    torch.set_num_threads(1)  # one evaluation process per core
    world = TabletopWorld()
    skills = load_skills(Path(skills_dir))
    _worker.update(world=world, skills=skills, max_steps=max_steps, entry=entry,
                   hooks=[_hook(world, skills, a, no_quaternion) for a in agents])


def _hook(world: TabletopWorld, skills, agent: str, no_quaternion: bool) -> RefinerHook:
    mask = None
    if no_quaternion:
        mask = rotation_free_mask(next(iter(skills.values())))
    return RefinerHook(world, load_policy(agent, skills), mask=mask)


def _hook_for(index: int) -> RefinerHook | None:
    hooks = _worker["hooks"]
    return hooks[index % len(hooks)] if hooks else None


def _skill_job(skill_id: str, seeds: list[int], agent: int) -> tuple[str, list[dict]]:
    runs = skill_success_rate(_worker["world"], _worker["skills"][skill_id], seeds, _worker["max_steps"],
                              hook=_hook_for(agent), entry=_worker["entry"])
    return skill_id, [{"seed": s, "agent": agent, "success": r.success, "steps": r.steps}
                      for s, r in zip(seeds, runs, strict=True)]


def _task_job(task: str, seed_set: int, seeds: list[int]) -> tuple[str, int, list[dict]]:
    out = []
    for seed in seeds:
        # Seed set i runs with the agent of training seed i (the paper's "x 2 seeds").
        run = run_task(_worker["world"], task, _worker["skills"], seed, _worker["max_steps"],
                       hook=_hook_for(seed_set), entry=_worker["entry"])
        out.append({"seed": seed, "completed": run.completed,
                    "skills": [[r.skill, r.success, r.steps] for r in run.runs],
                    "entry_steps": [r.entry_steps for r in run.runs]})
    return task, seed_set, out


def _transition_job(prev: str, skill: str, seed_set: int, seeds: list[int]) -> list[dict]:
    out = []
    for seed in seeds:
        # Seed set i runs with the agent of training seed i, as the tasks do.
        trial = run_transition_trial(_worker["world"], _worker["skills"], prev, skill, seed,
                                     hook=_hook_for(seed_set), max_steps=_worker["max_steps"],
                                     entry=_worker["entry"])
        out.append({"seed_set": seed_set, **trial.to_dict()})
    return out


def _chunks(seq: list[int], n: int) -> list[list[int]]:
    size = max(1, (len(seq) + n - 1) // n)
    return [seq[i:i + size] for i in range(0, len(seq), size)]


def evaluate(skills_dir: Path, policy: str, skill_trials: int, task_trials: int, seed_sets: list[int],
             tasks: list[str], workers: int, max_steps: int = SKILL_STEP_LIMIT, agents: list[str] | None = None,
             no_quaternion: bool = False, engine: str = "local", ray_address: str | None = None,
             entry: str = "auto") -> dict:
    skills = load_skills(skills_dir)  # fail fast, in this process, with the file's name
    agents = list(agents or [])
    if (policy == "n-gmm") != (not agents):
        raise SkillgraphError("--agents is required for sac-n-gmm / n-sac-gmm and meaningless for n-gmm")
    for a in agents:  # fail fast here too: a bad checkpoint names itself before any worker starts
        load_policy(a, skills)
    # ("skill", skill id, seeds, agent) and ("task", task, seed set, seeds)
    jobs: list[tuple[str, str, list[int], int] | tuple[str, str, int, list[int]]] = []
    for s in SKILLS:
        seeds = skill_seeds(seed_sets[0], skill_trials)
        for agent in range(max(1, len(agents))):
            jobs += [("skill", s.skill_id, chunk, agent) for chunk in _chunks(seeds, 4)]
    for task in tasks:
        for ss in seed_sets:
            base = TASK_SEED_BASE + ss * TASK_SEED_STRIDE
            jobs += [("task", task, ss, chunk) for chunk in _chunks(list(range(base, base + task_trials)), 2)]
    per_skill_runs: dict[str, list[dict]] = {s.skill_id: [] for s in SKILLS}
    per_task_runs: dict[str, dict[int, list[dict]]] = {t: {ss: [] for ss in seed_sets} for t in tasks}
    with job_pool(engine, workers, _init_worker, (str(skills_dir), max_steps, agents, no_quaternion, entry),
                  ray_address) as pool:
        futures = [pool.submit(_skill_job, *j[1:]) if j[0] == "skill" else pool.submit(_task_job, *j[1:])
                   for j in jobs]
        for fut in tqdm(futures, desc=f"eval {policy}", unit="job", file=sys.stderr, dynamic_ncols=True):
            res = fut.result()
            if len(res) == 2:
                per_skill_runs[res[0]] += res[1]
            else:
                per_task_runs[res[0]][res[1]] += res[2]
    per_skill = {}
    for sid, runs in per_skill_runs.items():
        ok = [r for r in runs if r["success"]]
        per_skill[sid] = {"trials": len(runs), "successes": len(ok), "success_rate": len(ok) / len(runs),
                          "mean_steps_when_successful": statistics.fmean(r["steps"] for r in ok) if ok else None}
    per_task = {}
    for task, by_seed in per_task_runs.items():
        seed_means = [statistics.fmean(r["completed"] for r in runs) for runs in by_seed.values()]
        every = [r["completed"] for runs in by_seed.values() for r in runs]
        n_skills = len(parse_task(task))
        per_task[task] = {
            "trials_per_seed": task_trials, "seeds": seed_sets,
            "mean_completed": statistics.fmean(every),
            "std_over_seeds": statistics.pstdev(seed_means) if len(seed_means) > 1 else 0.0,
            "per_seed_mean": seed_means,
            "histogram": [every.count(i) for i in range(n_skills + 1)],
            "first_failure": _first_failures(by_seed),
        }
    return {"per_skill": per_skill, "per_task": per_task,
            "raw": {"skills": per_skill_runs, "tasks": {t: {str(k): v for k, v in d.items()}
                                                        for t, d in per_task_runs.items()}}}


def skill_seeds(seed_set: int, trials: int) -> list[int]:
    base = SKILL_SEED_BASE + seed_set * TASK_SEED_STRIDE
    return list(range(base, base + trials))


def transition_seeds(seed_set: int, trials: int) -> list[int]:
    base = TRANSITION_SEED_BASE + seed_set * TASK_SEED_STRIDE
    return list(range(base, base + trials))


def evaluate_transitions(skills_dir: Path, policy: str, trials: int, seed_sets: list[int],
                         pairs: list[tuple[str, str]], workers: int, max_steps: int = SKILL_STEP_LIMIT,
                         agents: list[str] | None = None, no_quaternion: bool = False, engine: str = "local",
                         ray_address: str | None = None, entry: str = "auto") -> dict:
    """The transition matrix (module docstring): per pair, ``trials`` starts per seed set."""
    skills = load_skills(skills_dir)  # fail fast, in this process, with the file's name
    agents = list(agents or [])
    if (policy == "n-gmm") != (not agents):
        raise SkillgraphError("--agents is required for sac-n-gmm / n-sac-gmm and meaningless for n-gmm")
    for a in agents:
        load_policy(a, skills)
    jobs = [(x, y, ss, chunk) for x, y in pairs for ss in seed_sets
            for chunk in _chunks(transition_seeds(ss, trials), 2)]
    raw: list[dict] = []
    with job_pool(engine, workers, _init_worker, (str(skills_dir), max_steps, agents, no_quaternion, entry),
                  ray_address) as pool:
        futures = [pool.submit(_transition_job, *j) for j in jobs]
        for fut in tqdm(futures, desc=f"transitions {policy}", unit="job", file=sys.stderr, dynamic_ncols=True):
            raw += fut.result()
    order = {pair_key(x, y): i for i, (x, y) in enumerate(pairs)}
    raw.sort(key=lambda t: (order[pair_key(t["prev"], t["skill"])], t["seed_set"], t["seed"]))
    summary = summarize_pairs(raw)
    mismatches = sum(p["start_mismatches"] for p in summary.values())
    if mismatches:
        log.warning("%d trials: the expert's rebuilt start differed from the policy's by more than %g",
                    mismatches, SAME_START_TOL)
    return {"pairs": summary,
            "per_seed_set": {str(ss): summarize_pairs(t for t in raw if t["seed_set"] == ss) for ss in seed_sets},
            "raw": raw}


def print_transition_tables(result: dict, out=None) -> None:
    """The pairs below POLICY_RATE_FLOOR (policy) and EXPERT_RATE_FLOOR (expert), worst first."""
    out = out or sys.stdout
    pairs = result["pairs"]
    none = [k for k, p in pairs.items() if not p["feasible"]]
    for who, floor in (("policy", POLICY_RATE_FLOOR), ("expert", EXPERT_RATE_FLOOR)):
        low = sorted((p[f"{who}_rate"], k) for k, p in pairs.items()
                     if p["feasible"] and p[f"{who}_rate"] < floor)
        name = result.get("label", result["policy"]) if who == "policy" else "scripted expert"
        print(f"\nTransitions below {100 * floor:.0f} % ({name}; {len(low)} of {len(pairs)} pairs)", file=out)
        if low:
            print(f"{'X>Y':<7} {'success':>9} {'rate':>7}  {'policy':>7} {'expert':>7} {'expert, longer':>15}",
                  file=out)
        for rate, k in low:
            p = pairs[k]
            print(f"{k:<7} {p[f'{who}_successes']:>4}/{p['feasible']:<4} {100 * rate:6.1f}%  "
                  f"{100 * p['policy_rate']:6.1f}% {100 * p['expert_rate']:6.1f}% "
                  f"{100 * p['expert_rate_extended']:14.1f}%", file=out)
        if who == "expert":
            print(f"(expert, longer: within {result['params']['expert_max_steps']} control steps, "
                  f"not {result['params']['max_steps_per_skill']})", file=out)
    if none:
        print(f"\nNo feasible start in {result['params']['transition_trials']} trials: {', '.join(none)}", file=out)


def _transitions_main(args, argv, label: str, out: Path) -> int:
    try:
        pairs = [parse_pair(p) for p in args.pairs] if args.pairs else list(TRANSITION_PAIRS)
    except ValueError as exc:
        print(f"skillgraph-eval: error: --pairs: {exc}", file=sys.stderr)
        return 2
    pairs = list(dict.fromkeys(pairs))  # a pair named twice is measured once
    try:
        if min(args.transition_trials, args.workers, args.max_steps) < 1:
            raise SkillgraphError("--transition-trials, --workers and --max-steps must be >= 1")
        check_engine(args.engine, args.workers, args.ray_address)
        t0 = time.perf_counter()
        measured = evaluate_transitions(args.skills_dir, args.policy, args.transition_trials, args.seeds, pairs,
                                        args.workers, args.max_steps, args.agents, args.no_quaternion,
                                        args.engine, args.ray_address, args.entry)
    except SkillgraphError as exc:
        print(f"skillgraph-eval: error: {exc}", file=sys.stderr)
        return 2
    result = {
        "kind": "transitions",
        **_provenance(args, label, argv),
        "params": {"transition_trials": args.transition_trials, "seed_sets": args.seeds,
                   "seeds": {str(ss): [s[0], s[-1]] for ss in args.seeds
                             for s in [transition_seeds(ss, args.transition_trials)]},
                   "pairs": [pair_key(x, y) for x, y in pairs], "prefix": "raw GMM skill (no refinement)",
                   "max_steps_per_skill": args.max_steps, "expert_max_steps": max(MAX_EXPERT_STEPS, args.max_steps),
                   "transition_seed_base": TRANSITION_SEED_BASE, "task_seed_stride": TASK_SEED_STRIDE,
                   "no_quaternion": args.no_quaternion, "ssp_region": asdict(SSP_REGION),
                   "entry": args.entry, "entry_spec": asdict(ENTRY)},
        **_run_record(args, t0),
        **measured,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "transitions.json").write_text(json.dumps(result, indent=1) + "\n")
    plot_transitions(result, out / "transitions.png")
    print_transition_tables(result)
    print(f"\nresults: {out / 'transitions.json'}, heatmap: {out / 'transitions.png'} ({result['elapsed_s']} s)")
    return 0


def _first_failures(by_seed: dict[int, list[dict]]) -> dict[str, int]:
    """How often each skill was the one that broke the chain."""
    out: dict[str, int] = {}
    for runs in by_seed.values():
        for r in runs:
            failed = [s for s, ok, _ in r["skills"] if not ok]
            if failed:
                out[failed[0]] = out.get(failed[0], 0) + 1
    return out


def _agent_meta(folder: str) -> dict:
    """What identifies a trained agent in the results: its config, seed and training length."""
    f = Path(folder) / "agent.json"
    if not f.is_file():
        return {"folder": folder}
    doc = json.loads(f.read_text())
    return {"folder": folder, "seed": doc.get("config", {}).get("seed"), "decisions": doc.get("decisions"),
            "sha256": _file_sha(Path(folder) / "sac.pt") if (Path(folder) / "sac.pt").is_file() else None}


def portable(token: str) -> str:
    """An absolute path inside the working directory as a relative one (results get committed: no
    machine's paths in them); anything else as it is."""
    path = Path(token)
    if not path.is_absolute():
        return token
    try:
        return path.relative_to(Path.cwd()).as_posix()
    except ValueError:
        return token


def _provenance(args: argparse.Namespace, label: str, argv: list[str] | None) -> dict:
    """What a result says about its policy and the command that made it."""
    agents = [portable(a) for a in args.agents or []]
    tokens = argv if argv is not None else sys.argv[1:]
    return {"policy": args.policy, "label": label, "agents": agents,
            "agent_meta": [_agent_meta(a) | {"folder": portable(a)} for a in args.agents or []],
            "command": " ".join(["skillgraph-eval", *map(portable, tokens)])}


def _run_record(args: argparse.Namespace, t0: float) -> dict:
    """The skill files (by hash), wall time, date and versions a result was measured with."""
    return {"skill_files": {s.skill_id: _file_sha(args.skills_dir / f"{s.slug}.json") for s in SKILLS},
            "elapsed_s": round(time.perf_counter() - t0, 1),
            "engine": {"engine": args.engine, "workers": args.workers, "ray_address": args.ray_address},
            "timestamp_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "versions": versions()}


def _file_sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def print_tables(result: dict, out=None) -> None:
    out = out or sys.stdout
    print(f"\nPer-skill success ({result['policy']}, {result['params']['skill_trials']} SSP starts each)", file=out)
    print(f"{'skill':<6} {'success':>9} {'rate':>7}", file=out)
    for sid, r in result["per_skill"].items():
        print(f"{sid:<6} {r['successes']:>4}/{r['trials']:<4} {100 * r['success_rate']:6.1f}%", file=out)
    p = result["params"]
    print(f"\nAverage skills completed per task ({p['task_trials']} trials x {len(p['seed_sets'])} seeds)", file=out)
    print(f"{'task':<10} {'mean':>6} {'std':>6}  per-seed means   first failures", file=out)
    for task, r in result["per_task"].items():
        per_seed = " ".join(f"{m:.2f}" for m in r["per_seed_mean"])
        print(f"{task:<10} {r['mean_completed']:6.2f} {r['std_over_seeds']:6.2f}  {per_seed:<16} {r['first_failure']}",
              file=out)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="skillgraph-eval", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", choices=POLICIES, default="n-gmm", help="what executes the skills (default n-gmm)")
    p.add_argument("--skills-dir", type=Path, default=SKILLS_DIR,
                   help="skill files (default: the shipped ones, policies/skills)")
    p.add_argument("--skill-trials", type=int, default=100, help="SSP starts per skill (default 100)")
    p.add_argument("--task-trials", type=int, default=50, help="trials per task and seed (default 50)")
    p.add_argument("--seeds", type=int, nargs="+", default=list(REPORTING_SEED_SETS),
                   help=f"evaluation seed sets (default {' '.join(map(str, REPORTING_SEED_SETS))}, the reporting sets; "
                        f"0-{TUNING_SEED_SETS[-1]} are tuning sets, {VALIDATION_SEED_SET} the validation set)")
    p.add_argument("--tasks", nargs="+", default=list(EVAL_TASKS), help="task strings (default: the paper's 8)")
    p.add_argument("--max-steps", type=int, default=SKILL_STEP_LIMIT,
                   help=f"control steps per skill, its entry move included (default {SKILL_STEP_LIMIT})")
    p.add_argument("--entry", choices=ENTRY_MODES, default="auto",
                   help="entry moves: auto (a skill that starts outside the SSP box transits there first, as the "
                        "graph's executor does; default), always, never (the skills as fitted)")
    add_engine_arguments(p, os.cpu_count() or 1, "processes, or Ray actors with --engine ray (default: all cores "
                                                  "here)")
    p.add_argument("--agents", nargs="+", default=None,
                   help="sac-n-gmm: skillgraph-train agent folders, one per training seed (seed set i uses "
                        "agent i); n-sac-gmm: folders holding one agent per skill")
    p.add_argument("--record-examples", type=int, default=0, metavar="N",
                   help="also run N trials per task on the node graph, recorded as bags (seeds from "
                        f"{EXAMPLE_SEED_BASE}), and write a video of one success and one failure per task into "
                        "<out>/examples/ (default 0: none)")
    p.add_argument("--no-quaternion", action="store_true",
                   help="ablation: the refiner's orientation deltas are zeroed (positions and priors only)")
    p.add_argument("--compare", type=Path, nargs="+", default=None, metavar="RESULTS",
                   help="instead of evaluating: plot these results.json files (or their folders) side by side")
    p.add_argument("--label", default=None,
                   help="name in plots and --compare (default: the policy, + -no-quat for the ablation)")
    p.add_argument("--transitions", action="store_true",
                   help="instead of per skill and per task: the transition matrix (Y after X, with the expert's "
                        "rate on the same starts)")
    p.add_argument("--transition-trials", type=int, default=20,
                   help="--transitions: starts per pair and seed set (default 20)")
    p.add_argument("--pairs", nargs="+", default=None, metavar="X>Y",
                   help='--transitions: the pairs to measure, e.g. "A>D" "C\'>B" (default: all 42)')
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default recordings/eval/<label>, with --transitions "
                        "recordings/eval/transitions-<label>)")
    return p


def compare(paths: list[Path], out: Path) -> int:
    """One Figure-4-style plot (tasks) and one per-skill plot of several evaluations."""
    results = []
    for p in paths:
        f = p / "results.json" if p.is_dir() else p
        try:
            results.append(json.loads(f.read_text()))
        except (OSError, ValueError) as exc:
            raise SkillgraphError(f"{f}: cannot read evaluation results: {exc}") from exc
    # Two results of one policy (the paper's recipe and a variant, both "sac-n-gmm") would be
    # one series: name those by their folder instead.
    names = [r.get("label") or r["policy"] for r in results]
    for p, r, name in zip(paths, results, names, strict=True):
        if names.count(name) > 1:
            r["label"] = (p if p.is_dir() else p.parent).name
    names = [r.get("label") or r["policy"] for r in results]
    if len(set(names)) < len(names):
        raise SkillgraphError(f"--compare: results share a name ({', '.join(names)}): give each its own folder "
                              f"or --label")
    out.mkdir(parents=True, exist_ok=True)
    plot_tasks(results, out / "tasks.png")
    plot_skills(results, out / "skills.png")
    tasks = list(results[0]["per_task"])
    w = max(14, *(len(n) + 2 for n in names))
    print(f"{'task':<12}" + "".join(f"{n:>{w}}" for n in names))
    for t in tasks:
        print(f"{t:<12}" + "".join(f"{r['per_task'][t]['mean_completed']:>{w}.2f}" if t in r["per_task"]
                                   else f"{'-':>{w}}" for r in results))
    print(f"\nplots: {out / 'tasks.png'}, {out / 'skills.png'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    label = args.label or args.policy + ("-no-quat" if args.no_quaternion else "")
    out = args.out or Path("recordings/eval") / label
    try:
        if args.compare:
            return compare(args.compare, args.out or Path("recordings/eval/compare"))
        if args.transitions:
            return _transitions_main(args, argv, label, args.out or Path("recordings/eval") / f"transitions-{label}")
        for t in args.tasks:
            parse_task(t)
        _check_examples(args)
        if min(args.skill_trials, args.task_trials, args.workers, args.max_steps) < 1:
            raise SkillgraphError("--skill-trials, --task-trials, --workers and --max-steps must be >= 1")
        t0 = time.perf_counter()
        check_engine(args.engine, args.workers, args.ray_address)
        result = evaluate(args.skills_dir, args.policy, args.skill_trials, args.task_trials, args.seeds,
                          args.tasks, args.workers, args.max_steps, args.agents, args.no_quaternion,
                          args.engine, args.ray_address, args.entry)
    except SkillgraphError as exc:
        print(f"skillgraph-eval: error: {exc}", file=sys.stderr)
        return 2
    result = {
        **_provenance(args, label, argv),
        "params": {"skill_trials": args.skill_trials, "task_trials": args.task_trials, "seed_sets": args.seeds,
                   "tasks": args.tasks, "max_steps_per_skill": args.max_steps,
                   "skill_seed_base": SKILL_SEED_BASE, "task_seed_base": TASK_SEED_BASE,
                   "skill_seeds": [skill_seeds(args.seeds[0], args.skill_trials)[i] for i in (0, -1)],
                   "task_seed_stride": TASK_SEED_STRIDE, "ssp_region": asdict(SSP_REGION),
                   "entry": args.entry, "entry_spec": asdict(ENTRY)},
        **_run_record(args, t0),
        **result,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(result, indent=1) + "\n")
    plot_tasks([result], out / "tasks.png")
    plot_skills([result], out / "skills.png")
    print_tables(result)
    print(f"\nresults: {out / 'results.json'}, plots: {out / 'tasks.png'}, {out / 'skills.png'} "
          f"({result['elapsed_s']} s)")
    if args.record_examples:
        try:
            _record_examples(args, out / "examples")
        except SkillgraphError as exc:
            print(f"skillgraph-eval: error: --record-examples: {exc}", file=sys.stderr)
            return 2
    return 0


def _check_examples(args: argparse.Namespace) -> None:
    """--record-examples is refused before the evaluation runs when the graph cannot run its policy."""
    if args.record_examples < 0:
        raise SkillgraphError(f"--record-examples must be >= 0, got {args.record_examples}")
    if args.record_examples and (args.policy == "n-sac-gmm" or args.no_quaternion):
        raise SkillgraphError("--record-examples: the graph runs one SAC-N-GMM agent with full deltas, not "
                              "n-sac-gmm's per-skill agents or --no-quaternion")


def _record_examples(args: argparse.Namespace, out: Path) -> dict:
    """``--record-examples N``: the graph's example runs (``ros_nodes.launch.examples``), started
    as a process so that this command needs no ROS; its ``examples.json`` is returned."""
    refiner = args.agents[0] if args.policy == "sac-n-gmm" and args.agents else "none"
    cmd = [sys.executable, "-m", "ros_nodes.launch.examples", "--tasks", *args.tasks,
           "--trials", str(args.record_examples), "--seed-base", str(EXAMPLE_SEED_BASE),
           "--policy", args.policy, "--refiner", str(refiner),
           "--skills-dir", str(args.skills_dir), "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    print(done.stdout, end="")
    if done.returncode != 0:
        last = done.stderr.strip().splitlines()[-1:] or [f"exit code {done.returncode}"]
        raise SkillgraphError(f"the graph's example runs failed: {last[0]}")
    return json.loads((out / "examples.json").read_text())


if __name__ == "__main__":
    sys.exit(main())
