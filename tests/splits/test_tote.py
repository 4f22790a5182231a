"""Strategy ``tote``: the picks of one tote share a role, by a salted hash of (cell, tote id)."""

from __future__ import annotations

from collections import defaultdict
from typing import TYPE_CHECKING

import numpy as np
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_FAILED, EXIT_OK, ConfigError, LakeError
from pickeval.ingest import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.splits import SplitRule, make_split, read_split
from tests.support.cell_logs import PERIOD_NS, START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

TOTE = SplitRule(strategy="tote")
runner = CliRunner()


def _roles_by_tote(lake: Path, name: str) -> dict[tuple[str, str], set[str]]:
    """(cell, tote) -> the roles its picks got in split ``name``."""
    picks = Lake(lake).table("picks", columns=["pick_id", "cell_id", "tote_id"]).to_pylist()
    tote_of = {p["pick_id"]: (p["cell_id"], p["tote_id"]) for p in picks}
    rows = read_split(lake, name)
    roles: dict[tuple[str, str], set[str]] = defaultdict(set)
    for pick, role in zip(rows["pick_id"].to_pylist(), rows["role"].to_pylist(), strict=True):
        roles[tote_of[pick]].add(role)
    return roles


def _log(root: Path, cell: str, name: str, *, first_scene: int = 0, tote_ids: bool = True) -> None:
    """Six scenes (three totes of two) of ``cell``, from scene ``first_scene`` of the day's run."""
    start = START_NS + first_scene * PERIOD_NS
    write_cell_log(root / cell / name, scenes=6, cell_id=cell, start_ns=start, tote_ids=tote_ids)


def _ingest(logs: Path, lake: Path) -> None:
    ingest([logs], lake, options=IngestOptions(topic_map=any_size_map(), workers=1))


def test_the_picks_of_a_tote_share_a_role_and_the_shares_hold_over_many_totes() -> None:
    totes = [f"T{k // 3:05d}" for k in range(30_000)]  # 10,000 totes of three picks each
    cells = ["cell-a"] * len(totes)
    roles, keys = TOTE.assign(
        [f"s{k}" for k in range(len(totes))], cells, np.zeros(len(totes), np.int64), tote_ids=totes
    )
    assert keys[:4] == ["cell-a|tote|T00000"] * 3 + ["cell-a|tote|T00001"]
    per_tote: dict[str, set[int]] = defaultdict(set)
    for tote, role in zip(totes, roles.tolist(), strict=True):
        per_tote[tote].add(role)
    assert all(len(r) == 1 for r in per_tote.values())
    shares = np.bincount([r.pop() for r in per_tote.values()], minlength=3) / len(per_tote)
    np.testing.assert_allclose(shares, [0.70, 0.15, 0.15], atol=0.015)
    # The same tote id at another cell is another tote; scene and time play no part.
    again, _ = TOTE.assign(["x"] * len(totes), ["cell-b"] * len(totes), np.arange(len(totes)), tote_ids=totes)
    assert (again != roles).mean() > 0.3
    same, _ = TOTE.assign(["y"] * len(totes), cells, np.arange(len(totes)) * 10**12, tote_ids=totes)
    np.testing.assert_array_equal(same, roles)


def test_the_rule_refuses_picks_without_a_tote() -> None:
    stamps = np.zeros(3, np.int64)
    with pytest.raises(ConfigError, match=r"1 of 3 picks have no tote id.*--strategy block"):
        TOTE.assign(["a", "b", "c"], ["c"] * 3, stamps, tote_ids=["T1", None, "T2"])
    with pytest.raises(ConfigError, match="needs a tote id per pick"):
        TOTE.assign(["a", "b", "c"], ["c"] * 3, stamps)
    assert TOTE.canonical() != SplitRule(strategy="block").canonical()


def test_a_lake_without_tote_ids_says_how_many_picks_lack_one_and_the_fix(tmp_path: Path) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    _log(logs, "cell-a", "log", tote_ids=True)
    _log(logs, "cell-old", "log", tote_ids=False)  # a recorder that does not write PickAttempt.tote_id
    _ingest(logs, lake)
    with pytest.raises(LakeError) as caught:
        make_split(lake, name="totes", rule=TOTE)
    text = str(caught.value)
    assert str(lake) in text and "6 of 12 picks have no tote id (cells: cell-old)" in text
    assert "--strategy block" in text and "PickAttempt.tote_id" in text
    assert not (lake / "splits").exists() or not list((lake / "splits").rglob("split-totes-*"))
    make_split(lake, name="blocks", rule=SplitRule(strategy="block"))  # the fix it names works

    result = runner.invoke(app, ["split", "--lake", str(lake), "--name", "totes", "--strategy", "tote"])
    assert result.exit_code == EXIT_FAILED and "6 of 12 picks have no tote id" in result.output
    assert "Traceback" not in result.output


def test_a_grown_tote_split_keeps_every_role_and_later_picks_join_their_tote(tmp_path: Path) -> None:
    logs, young, full = tmp_path / "logs", tmp_path / "young", tmp_path / "full"
    _log(logs, "cell-a", "morning")
    _ingest(logs, young)
    result = runner.invoke(app, ["split", "--lake", str(young), "--name", "grow", "--strategy", "tote"])
    assert result.exit_code == EXIT_OK, result.output
    before = dict(zip(*(read_split(young, "grow")[c].to_pylist() for c in ("pick_id", "role")), strict=True))
    # Later: the same cell presents its totes again (the same ids), and another cell's logs arrive.
    _log(logs, "cell-a", "afternoon", first_scene=6)
    _log(logs, "cell-b", "morning")
    _ingest(logs, young)
    grown = make_split(young, name="grow", rule=TOTE)
    assert grown.added == 12 and grown.existing == len(before) == 6
    after = dict(zip(*(read_split(young, "grow")[c].to_pylist() for c in ("pick_id", "role")), strict=True))
    assert {p: after[p] for p in before} == before
    roles = _roles_by_tote(young, "grow")
    assert len(roles) == 6 and all(len(r) == 1 for r in roles.values())  # cell-b's totes are its own
    _ingest(logs, full)
    make_split(full, name="grow", rule=TOTE)
    full_rows = read_split(full, "grow")
    assert dict(zip(full_rows["pick_id"].to_pylist(), full_rows["role"].to_pylist(), strict=True)) == after


def test_a_simulated_lake_split_by_tote_never_straddles_a_tote(lake_copy: Path) -> None:
    report = make_split(lake_copy, name="totes", rule=TOTE)
    picks = Lake(lake_copy).table("picks", columns=["cell_id", "tote_id"])
    assert report.added == picks.num_rows and picks["tote_id"].null_count == 0
    roles = _roles_by_tote(lake_copy, "totes")
    assert len(roles) >= 6 and all(len(r) == 1 for r in roles.values())
    keys = set(read_split(lake_copy, "totes")["group_key"].to_pylist())
    assert keys == {f"{cell}|tote|{tote}" for cell, tote in roles}
