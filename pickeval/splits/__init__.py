"""Splits: a deterministic, stored assignment of every pick to train / validation / test.

>>> make_split(lake, name="by-time", rule=SplitRule(strategy="time", test_from="2026-03-05"))
>>> read_split(lake, "by-time", role="test")

See `pickeval.splits.rule` for the strategies (scene, block, tote, time, cell) and why a split by time,
totes or blocks is the honest default for a claim that a model generalises.
"""

from __future__ import annotations

from pickeval.splits.rule import SplitRule, Strategy
from pickeval.splits.store import SplitReport, list_splits, make_split, read_split, split_rule

__all__ = ["SplitReport", "SplitRule", "Strategy", "list_splits", "make_split", "read_split", "split_rule"]
