"""The split store where mutation testing (``make mutation``) found its tests silent: a lake whose
picks carry an empty tote id rather than none (strategy 'tote' must refuse it as it refuses a null),
the refusals' words (picks without their scene, no split in a lake without splits, a split of two
rules, a stored rule that does not load), who the lock file says holds the lake, and the split's
file names."""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING

import pyarrow as pa
import pytest

from pickeval.errors import ConfigError, LakeError
from pickeval.lake import Lake
from pickeval.lake.layout import LOCK_FILE
from pickeval.lake.results import write_partitioned
from pickeval.lake.transaction import transaction
from pickeval.splits import SplitRule, make_split, read_split, split_rule
from pickeval.splits import store as store_module
from tests.support.pick_lake import START_NS, LoggedScene, write_pick_lake

if TYPE_CHECKING:
    from pathlib import Path

    import numpy as np

_NS = 1_000_000_000


def test_an_empty_tote_id_is_no_tote_id_and_the_refusal_says_what_to_do(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    scenes = [LoggedScene("cell-b", START_NS + k * 60 * _NS, tote_id="" if k < 3 else "T1") for k in range(5)]
    scenes += [
        LoggedScene("cell-a", START_NS + k * 60 * _NS, tote_id="" if k == 0 else "T2") for k in range(2)
    ]
    write_pick_lake(lake, scenes)
    with pytest.raises(LakeError) as err:
        make_split(lake, name="totes", rule=SplitRule(strategy="tote"))
    assert str(err.value) == (
        f"{lake}: 4 of 7 picks have no tote id (cells: cell-a, cell-b), so strategy 'tote' cannot group "
        "them; split with `--strategy block`, or re-ingest the logs from a recorder that writes "
        "`PickAttempt.tote_id`"
    )


def _two_cell_lake(root: Path) -> Path:
    scenes = [
        LoggedScene(cell, START_NS + k * 60 * _NS, picks=2) for cell in ("cell-a", "cell-b") for k in range(4)
    ]
    write_pick_lake(root, scenes)
    return root


def test_picks_whose_scene_rows_are_gone_are_refused_naming_the_check_to_run(tmp_path: Path) -> None:
    lake = _two_cell_lake(tmp_path / "lake")
    gone = [p for p in Lake(lake).files("scenes") if "cell-b" in str(p)]
    assert gone
    with transaction(lake, app_id="tests drop scenes") as tx:
        tx.remove("scenes", gone)
    with pytest.raises(LakeError) as err:
        make_split(lake, name="s")
    assert str(err.value) == (
        f"{lake}: picks without their scene row; run `pickeval lake check --lake {lake}`"
    )


def test_the_lake_lock_names_the_split_while_it_is_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The lock file tells the next writer who holds the lake (its refusal quotes it)."""
    lake = _two_cell_lake(tmp_path / "lake")
    seen: list[str] = []
    new_picks = store_module._new_picks

    def reading_the_lock(store: Lake, known: set[str]) -> tuple[pa.Table, np.ndarray]:
        seen.append((lake / LOCK_FILE).read_text())
        return new_picks(store, known)

    monkeypatch.setattr(store_module, "_new_picks", reading_the_lock)
    make_split(lake, name="s")
    assert seen == [f"pickeval split (pid {os.getpid()})\n"]


def test_a_split_s_files_are_named_after_it(tmp_path: Path) -> None:
    lake = _two_cell_lake(tmp_path / "lake")
    make_split(lake, name="alpha")
    make_split(lake, name="beta", rule=SplitRule(strategy="block", block_minutes=30))
    names = sorted(p.name.rsplit("-", 2)[0] for p in Lake(lake).files("splits"))
    # one file per partition (two cells, one day) and split
    assert names == ["split-alpha", "split-alpha", "split-beta", "split-beta"]


def test_a_lake_without_splits_says_it_has_none(tmp_path: Path) -> None:
    lake = _two_cell_lake(tmp_path / "lake")
    with pytest.raises(ConfigError) as err:
        read_split(lake, "nope")
    assert str(err.value) == (
        f"{lake}: no split 'nope' (splits: none); run `pickeval split --lake {lake} --name nope` first"
    )


def _restamp(lake: Path, name: str, rule_text: str, *, picks: int | None = None) -> None:
    """Rewrite split ``name``'s rows with ``rule_text`` as their rule (the first ``picks`` of them
    only, when given), with the project's own writer, as a damaged or foreign lake would hold them."""
    store = Lake(lake)
    rows = read_split(store, name)
    n = rows.num_rows if picks is None else picks
    rules = [rule_text] * n + rows.column("rule").to_pylist()[n:]
    rows = rows.set_column(rows.schema.get_field_index("rule"), "rule", pa.array(rules, pa.string()))
    with store.lock("tests"):
        write_partitioned(
            store, "splits", rows, prefix="split-x", key="pick_id", replaces=store.files("splits")
        )


def test_a_split_of_two_rules_is_refused_with_what_to_do(tmp_path: Path) -> None:
    lake = _two_cell_lake(tmp_path / "lake")
    make_split(lake, name="s")
    _restamp(lake, "s", SplitRule(strategy="block").canonical(), picks=3)
    with pytest.raises(LakeError) as err:
        split_rule(lake, "s")
    assert str(err.value) == "split 's' holds rows of 2 rules; remove its files and make it again"


def test_a_stored_rule_that_does_not_load_names_the_split(tmp_path: Path) -> None:
    lake = _two_cell_lake(tmp_path / "lake")
    make_split(lake, name="s")
    _restamp(lake, "s", json.dumps({"strategy": "scene", "train": 2.0}))
    with pytest.raises(ConfigError) as err:
        split_rule(lake, "s")
    assert str(err.value).startswith("split 's': ")
