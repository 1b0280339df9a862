"""The nodes' spinner A/B: the private-API DirectSpinner against rclpy's EventsExecutor.

    python bench/spinner_ab.py --rounds 5        # -> bench/spinner_ab.json

Each round runs ``bench/graph_ab.py`` once per side, in turn (the lockstep graph / in-process
ratio, no images; ``SKILLGRAPH_SPINNER=events`` puts every node on the EventsExecutor, see
``ros_nodes.runtime.node_main``), so the host's drift falls on both sides; the sides compare
by their medians.
"""

from __future__ import annotations

import statistics

import benchlib  # the checkout on sys.path

SIDES = {"direct": [], "events": ["SKILLGRAPH_SPINNER=events"]}


def one(side: str) -> dict:
    got = benchlib.graph_ab(benchlib.REPO, side, *SIDES[side])
    if "failed" in got:
        raise SystemExit(f"{side}: no RESULT line:\n{got['failed']}")
    return got


def main(argv: list[str] | None = None) -> int:
    p = benchlib.parser(__doc__, __file__)
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args(argv)
    watch = benchlib.start()  # the machine's load around the run, in the JSON
    rounds = benchlib.alternating_rounds(args.rounds, SIDES, one)
    medians = {s: statistics.median(r[s]["ratio"] for r in rounds) for s in SIDES}
    result = {**benchlib.header(__file__), "params": benchlib.params(args), "rounds": rounds,
              "median_ratio": medians, "events_over_direct": round(medians["events"] / medians["direct"], 3)}
    benchlib.save(result, args.out, watch)
    print(f"median ratio: direct {medians['direct']:.3f}, events {medians['events']:.3f} "
          f"(events / direct {result['events_over_direct']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
