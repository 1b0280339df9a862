"""Skills made for tests (unit and graph): a known skill moved, so a swap is visible in the targets."""

from __future__ import annotations

import json

import numpy as np

from skillgraph.skills.skill_file import skill_from_dict, skill_to_dict


def shifted(skill, dz: float = 0.03, k: int | None = None):
    """The skill with every mean (and the goal) moved up by ``dz``: a different motion, same K."""
    doc = skill_to_dict(skill)
    doc["means"] = [[*m[:2], m[2] + dz, *m[3:]] for m in doc["means"]]
    doc["goal"] = [*doc["goal"][:2], doc["goal"][2] + dz, *doc["goal"][3:]]
    if k is not None:  # keep the first k components, renormalised
        doc["n_components"], doc["means"], doc["covariances"] = k, doc["means"][:k], doc["covariances"][:k]
        doc["priors"] = (np.array(doc["priors"][:k]) / np.sum(doc["priors"][:k])).tolist()
    return skill_from_dict(json.loads(json.dumps(doc)), where="test")
