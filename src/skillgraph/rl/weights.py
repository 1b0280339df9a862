"""Checks on loaded weights: a checkpoint whose tensors are not finite is refused by name.

A checkpoint of all-NaN weights loads "fine" (shapes match) and then every decision is a
NaN that the refiner repairs to the zero delta -- a silent no-op agent. Refusing it at
load time, naming the file and the tensor, is the only place the cause is still visible.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch

from skillgraph.errors import CheckpointError

__all__ = ["require_finite"]


def require_finite(tensors: Mapping[str, Any], where: str) -> None:
    """CheckpointError naming ``where`` and the first tensor of ``tensors`` holding NaN/inf."""
    for name, value in tensors.items():
        if isinstance(value, torch.Tensor) and value.is_floating_point() and not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise CheckpointError(f"{where}: tensor '{name}' holds {bad} NaN/inf value(s) of {value.numel()}: "
                                  "a diverged or damaged checkpoint, refused")
