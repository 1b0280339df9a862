"""The ``--workers`` / ``--engine`` / ``--ray-address`` options every scaled-out command shares."""

from __future__ import annotations

import argparse

from skillgraph.scale.engines import ENGINES


def add_engine_arguments(group: argparse._ActionsContainer, workers_default: int | None, workers_help: str) -> None:
    group.add_argument("--workers", type=int, default=workers_default, metavar="N", help=workers_help)
    group.add_argument("--engine", choices=ENGINES, default="local",
                       help="local: processes on this machine (default); ray: Ray actors, on this machine "
                            "(started for the run, no dashboard) or on the cluster of --ray-address; the same "
                            "seeds give the same results on either")
    group.add_argument("--ray-address", default=None, metavar="ADDR",
                       help="--engine ray: join this cluster ('auto' or host:port of 'ray start --head') instead "
                            "of starting Ray here; an address that does not answer fails within 30 s")
