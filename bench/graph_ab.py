"""One lockstep ratio (graph / in-process, no images) per call: for A/B runs of two checkouts.

    git worktree add ../base HEAD~1            # the "before" code, beside this checkout
    for r in 1 2 3 4; do
        (cd ../base && python bench/graph_ab.py before) ; python bench/graph_ab.py after
    done

Each call measures one graph of *its own* checkout (``bench/graph.py``'s
``measure_control_graph``: 2.5 s steady-state window, the in-process peer with the graph
paused right before and after) and prints ``RESULT <label> <ratio> <graph/s> <peer/s>``.
Alternating the two checkouts round by round puts the host's drift (up to ~1.8x over
minutes here) on both sides; compare medians, never single rounds. Extra ``KEY=VALUE``
arguments are set in the environment of the nodes (e.g. a Fast DDS profile:
``FASTRTPS_DEFAULT_PROFILES_FILE=profile.xml`` -- Fast DDS 2.14 reads that name).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import graph as bench_graph  # bench/graph.py of this checkout (it imports bench/benchlib.py)


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    label, env = argv[0], dict(a.split("=", 1) for a in argv[1:])
    os.environ.update(env)
    bench_graph.prepare_environment()
    from sim_bridge.tabletop.world import TabletopWorld
    from skillgraph_cli.evaluate import load_skills

    world = TabletopWorld()
    skills = load_skills(bench_graph.SKILLS_DIR)
    try:
        m = bench_graph.measure_control_graph(
            Path(tempfile.mkdtemp(prefix="skillgraph-ab-")), bench_graph.TASK_UNIT * 60, 0, 0, 2.5, 0.5, 90,
            peer=lambda: bench_graph.inprocess_rate(world, skills, bench_graph.TASK_UNIT, 0, 1.25))
    finally:
        world.close()
    print(f"RESULT {label} {m['steps_per_s'] / m['peer_steps_per_s']:.3f} {m['steps_per_s']:.0f} "
          f"{m['peer_steps_per_s']:.0f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
