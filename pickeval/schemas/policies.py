"""The logging policy's side of a pick, as the log contract carries it (``PickAttempt`` format 4).

An off-policy estimate weighs each logged pick by how likely the logging policy was to execute it, so
the lake keeps that probability (``picks.propensity``) and where it came from (``picks.propensity_source``):

- ``logged``: the cell logged it (``PickAttempt.propensity``);
- ``uniform-by-policy``: the log carries none (a recorder older than format 4), but its policy draws
  uniformly (`UNIFORM_POLICIES`), so it is 1/K for the K candidates the scene logged;
- null: neither the log nor the policy tells it.
"""

from __future__ import annotations

__all__ = [
    "PROPENSITY_LOGGED",
    "PROPENSITY_SOURCES",
    "PROPENSITY_UNIFORM_BY_POLICY",
    "UNIFORM_POLICIES",
]

PROPENSITY_LOGGED = "logged"
PROPENSITY_UNIFORM_BY_POLICY = "uniform-by-policy"
PROPENSITY_SOURCES: tuple[str, ...] = (PROPENSITY_LOGGED, PROPENSITY_UNIFORM_BY_POLICY)

UNIFORM_POLICIES: frozenset[str] = frozenset({"random", "uniform"})
"""Policy names (``PickAttempt.policy``) that execute a uniformly drawn candidate of the scene."""
