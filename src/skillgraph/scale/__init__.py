"""Scaling out: where independent jobs run (a local process pool or Ray)."""
