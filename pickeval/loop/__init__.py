"""The closed loop: a checkpoint as the synthetic cell's picker.

`simulate_closed_loop` (``pickeval simulate --policy model:CKPT``) runs cells whose executed candidate
a model chooses (`ModelPolicy`: argmax of its scores, or no pick below a threshold), scoring every
candidate of the scene the cell just rendered through the lake path's own feature code
(`pickeval.loop.scoring`). Composes `pickeval.sim` (which knows no model: it takes a
`pickeval.sim.policy.ScenePolicy`), `pickeval.features` and `pickeval.models`.
"""

from __future__ import annotations

from pickeval.loop.policy import RULES, ModelPolicy, load_policy, parse_policy
from pickeval.loop.run import simulate_closed_loop
from pickeval.loop.scoring import ClosedLoopModelError, candidate_features, load_scorer

__all__ = [
    "RULES",
    "ClosedLoopModelError",
    "ModelPolicy",
    "candidate_features",
    "load_policy",
    "load_scorer",
    "parse_policy",
    "simulate_closed_loop",
]
