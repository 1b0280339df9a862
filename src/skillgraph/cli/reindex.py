"""``skillgraph-reindex``: recover a bag whose recorder was killed (see ``skillgraph.bags.split``)."""

from skillgraph.bags.split import reindex_main as main

__all__ = ["main"]
