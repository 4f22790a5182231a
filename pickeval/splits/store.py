"""The ``splits`` table: `make_split` assigns every pick of the lake a role and stores it; `read_split`
gives the roles back, so every model, every evaluation and every later re-evaluation sees the same
test picks."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.config import load_config
from pickeval.errors import ConfigError, LakeError
from pickeval.lake import Lake
from pickeval.lake.results import read_result, write_partitioned
from pickeval.schemas.results import ROLES, SPLITS
from pickeval.schemas.tabular import Tabular
from pickeval.splits.rule import SplitRule

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["SplitReport", "list_splits", "make_split", "read_split", "split_rule"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


@dataclass(frozen=True)
class SplitReport(Tabular):
    name: str
    rule: SplitRule
    added: int  # picks assigned by this call
    existing: int  # picks the split held before
    roles: dict[str, int] = field(default_factory=dict)  # picks per role, all of the split

    def to_arrow(self) -> pa.Table:
        """One row per role: the split, its strategy, the role and its picks."""
        return pa.Table.from_pylist(
            [
                {
                    "split": self.name,
                    "strategy": self.rule.strategy,
                    "role": role,
                    "picks": self.roles.get(role, 0),
                }
                for role in ROLES
            ]
        )

    def lines(self) -> list[str]:
        counts = ", ".join(f"{role} {self.roles.get(role, 0)}" for role in ROLES)
        lines = [
            f"split {self.name} ({self.rule.strategy}): {self.added} picks assigned, {self.existing} kept",
            f"roles: {counts}",
        ]
        empty = [role for role in ROLES if not self.roles.get(role)]
        if empty:
            hints = {
                "block": " (shorter --block-minutes make more blocks)",
                "tote": " (too few totes for the shares)",
            }
            hint = hints.get(self.rule.strategy, "")
            lines.append(f"warning: no picks in role(s) {', '.join(empty)}{hint}")
        return lines


def check_name(name: str) -> str:
    if not _NAME.match(name):
        msg = f"split name {name!r}: use 1-64 letters, digits, '-' or '_', starting with a letter or digit"
        raise ConfigError(msg)
    return name


def _store(lake: Lake | Path | str) -> Lake:
    return lake if isinstance(lake, Lake) else Lake(lake)


def list_splits(lake: Lake | Path | str) -> list[str]:
    rows = read_result(_store(lake), "splits").column("split")
    return sorted(set(rows.to_pylist()))


def read_split(lake: Lake | Path | str, name: str, *, role: str | None = None) -> pa.Table:
    """Rows (split, pick_id, scene_id, role, group_key, rule, cell_id, date) of split ``name``, of one
    ``role`` when given. `ConfigError` naming the splits there are when the lake has no such split."""
    store = _store(lake)
    if role is not None and role not in ROLES:
        msg = f"role {role!r}: must be one of {', '.join(ROLES)}"
        raise ConfigError(msg)
    rows = read_result(store, "splits", filter=pc.field("split") == name)
    if rows.num_rows == 0:
        known = list_splits(store)
        msg = (
            f"{store.path}: no split {name!r} (splits: {', '.join(known) or 'none'}); "
            f"run `pickeval split --lake {store.path} --name {name}` first"
        )
        raise ConfigError(msg)
    return rows.filter(pc.field("role") == role) if role is not None else rows


def split_rule(lake: Lake | Path | str, name: str) -> SplitRule:
    """The rule split ``name`` was made with."""
    rules = set(read_split(lake, name).column("rule").unique().to_pylist())
    if len(rules) != 1:
        msg = f"split {name!r} holds rows of {len(rules)} rules; remove its files and make it again"
        raise LakeError(msg)
    data: dict[str, object] = json.loads(str(rules.pop()))
    return load_config(SplitRule, data, origin=f"split {name!r}")


def _new_picks(lake: Lake, known: set[str]) -> tuple[pa.Table, np.ndarray]:
    picks = lake.table("picks", columns=["pick_id", "scene_id", "cell_id", "date", "tote_id"])
    if known:
        picks = picks.filter(pc.invert(pc.is_in(picks["pick_id"], pa.array(sorted(known)))))
    scenes = lake.table("scenes", columns=["scene_id", "stamp_ns"])
    joined = picks.join(scenes, "scene_id", join_type="left outer")
    stamps = joined["stamp_ns"].to_numpy(zero_copy_only=False)
    if joined.num_rows and np.isnan(stamps.astype(np.float64)).any():
        msg = f"{lake.path}: picks without their scene row; run `pickeval lake check --lake {lake.path}`"
        raise LakeError(msg)
    return joined, stamps.astype(np.int64)


def _check_tote_ids(lake: Lake, picks: pa.Table) -> None:
    """Strategy ``tote`` needs every pick's tote; say how many picks lack one and what to do instead."""
    lacking = picks.filter(pc.fill_null(pc.equal(picks["tote_id"], ""), True))
    if lacking.num_rows:
        cells = sorted(set(lacking["cell_id"].to_pylist()))
        msg = (
            f"{lake.path}: {lacking.num_rows} of {picks.num_rows} picks have no tote id (cells: "
            f"{', '.join(cells)}), so strategy 'tote' cannot group them; split with `--strategy block`, "
            "or re-ingest the logs from a recorder that writes `PickAttempt.tote_id`"
        )
        raise LakeError(msg)


def make_split(
    lake: Lake | Path | str, *, name: str = "default", rule: SplitRule | None = None
) -> SplitReport:
    """Assign every pick of ``lake`` not yet in split ``name`` a role by ``rule`` and store it.

    A split is extended, never redrawn: re-running adds the picks that arrived since, by the same rule,
    and leaves every stored row as it is. Asking for an existing split with another rule is refused.
    """
    store = _store(lake)
    check_name(name)
    rule = rule or SplitRule()
    with store.lock("pickeval split"):
        existing = read_result(store, "splits", filter=pc.field("split") == name)
        if existing.num_rows:
            stored = split_rule(store, name)
            if stored != rule:
                msg = (
                    f"split {name!r} exists with another rule ({stored.canonical()}); a split never moves "
                    "its picks: choose a new --name for the new rule"
                )
                raise ConfigError(msg)
        picks, stamps = _new_picks(store, set(existing.column("pick_id").to_pylist()))
        if picks.num_rows:
            if rule.strategy == "tote":
                _check_tote_ids(store, picks)
            roles, keys = rule.assign(
                picks.column("scene_id").to_pylist(),
                picks.column("cell_id").to_pylist(),
                stamps,
                tote_ids=picks.column("tote_id").to_pylist(),
            )
            rows = pa.table(
                {
                    "split": pa.array([name] * picks.num_rows, pa.string()),
                    "pick_id": picks["pick_id"],
                    "scene_id": picks["scene_id"],
                    "role": pa.array(np.array(ROLES, dtype=object)[roles].tolist(), pa.string()),
                    "group_key": pa.array(keys, pa.string()),
                    "rule": pa.array([rule.canonical()] * picks.num_rows, pa.string()),
                    "cell_id": picks["cell_id"],
                    "date": picks["date"],
                },
                schema=SPLITS,
            )
            write_partitioned(store, "splits", rows, prefix=f"split-{name}", key="pick_id")
        all_rows = read_result(store, "splits", filter=pc.field("split") == name)
    counts = dict.fromkeys(ROLES, 0)
    for role in all_rows.column("role").to_pylist():
        counts[role] += 1
    return SplitReport(name=name, rule=rule, added=picks.num_rows, existing=existing.num_rows, roles=counts)
