"""The one validator of the grid scenes' reward configs (stacking, assembly): every field a
finite number, thresholds >= 0, the stable-step count an integer >= 1."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np


def check_reward_config(config: Any, error: type[Exception], *, signed: tuple[str, ...] = (),
                        positive: tuple[str, ...] = ()) -> None:
    """Raise ``error`` naming the first unusable field of the dataclass ``config``.

    ``signed`` fields may be negative (heights, not thresholds); ``positive`` ones must be > 0."""
    name = type(config).__name__
    for f in fields(config):
        value = getattr(config, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise error(f"{name}.{f.name} must be a number, got {type(value).__name__} {value!r}")
        if not math.isfinite(float(value)):
            raise error(f"{name}.{f.name} must be finite, got {value!r}")
        if f.name not in signed and value < 0:
            raise error(f"{name}.{f.name} must be >= 0, got {value!r}")
        if f.name in positive and value <= 0:
            raise error(f"{name}.{f.name} must be > 0, got {value!r}")
    stable = config.stable_steps
    if int(stable) != stable or stable < 1:
        raise error(f"{name}.stable_steps must be an integer >= 1, got {stable!r}")
