"""``skillgraph-reindex BAG``: recover a bag whose recorder was killed.

    skillgraph-reindex recordings/run1
    skillgraph-reindex recordings/run1/run1_3.mcap     # one file of the bag

What it does and what is lost: :mod:`skillgraph.bags.reindex`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from skillgraph.bags.reindex import reindex_bag
from skillgraph.errors import BagError

__all__ = ["main"]


def main(args: Sequence[str] | None = None) -> int:
    """Reindex the bag named in ``args`` (``sys.argv`` when None); exit 0 with a report, 1 with an
    error naming the file."""
    parser = argparse.ArgumentParser(
        prog="skillgraph-reindex",
        description=(
            "Rebuild metadata.yaml and a valid MCAP for a bag whose recorder was killed. "
            "Every complete chunk is recovered; a recovered file replaces the original, "
            "which is kept as <name>.mcap.broken."
        ),
    )
    parser.add_argument("bag", type=Path, help="the bag directory (or one of its .mcap files)")
    ns = parser.parse_args(list(args) if args is not None else None)
    try:
        report = reindex_bag(ns.bag)
    except (BagError, OSError) as exc:
        print(f"skillgraph-reindex: error: {exc}", file=sys.stderr)
        return 1
    print(report.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
