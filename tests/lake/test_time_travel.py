"""Time travel and housekeeping: `--as-of VERSION` re-reads exactly that snapshot, `lake history` lists
the versions, `lake vacuum` lists (dry run) or deletes the files no snapshot within --retain needs."""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.lake import Lake
from pickeval.lake.snapshot import read_snapshot
from tests.support.pick_lake import DAY_NS, START_NS, LoggedScene, write_pick_lake

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


def _two_versions(root: Path) -> Path:
    write_pick_lake(root, [LoggedScene("c1", START_NS, picks=2)], tag="a")
    write_pick_lake(root, [LoggedScene("c1", START_NS + DAY_NS, picks=3)], tag="b")
    return root


def test_sql_as_of_reads_that_snapshot_and_history_names_the_versions(tmp_path: Path) -> None:
    lake = _two_versions(tmp_path / "lake")
    count = ["sql", "SELECT count(*) AS n FROM picks", "--lake", str(lake), "--format", "csv"]
    assert runner.invoke(app, count).output.split() == ['"n"', "5"]
    old = runner.invoke(app, [*count, "--as-of", "0"])
    assert old.exit_code == 0 and old.output.split() == ['"n"', "2"]
    missing = runner.invoke(app, [*count, "--as-of", "7"])
    assert missing.exit_code == 2 and "no snapshot 7; the lake's latest is 1" in missing.output
    listed = runner.invoke(app, ["lake", "history", "--lake", str(lake)])
    assert [line.split()[0] for line in listed.output.splitlines()] == ["1", "0"]
    assert all(line.endswith("tests pick lake") for line in listed.output.splitlines())


def test_vacuum_is_a_dry_run_until_applied_and_keeps_what_snapshots_need(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    write_pick_lake(lake, [LoggedScene("c1", START_NS)], tag="a")
    store = Lake(lake)
    (old,) = store.files("picks")
    with store.lock("test"), store.transaction(app_id="test replace") as tx:  # the source replaced
        new = old.with_name("part-b0.parquet")
        shutil.copy(old, new)
        tx.remove("picks", [old])
        tx.add("picks", [new])
    stray = old.with_name("part-c0.parquet")  # a killed run's file, never committed
    shutil.copy(old, stray)
    kept = runner.invoke(app, ["lake", "vacuum", "--lake", str(lake)])
    assert kept.exit_code == 0 and kept.output.splitlines()[-1].startswith("0 files to delete")
    old_manifest = read_snapshot(lake, 0).manifest_path
    assert old_manifest is not None
    dry = runner.invoke(app, ["lake", "vacuum", "--lake", str(lake), "--retain", "0"])
    assert sorted(dry.output.splitlines()[:-1]) == sorted(
        f"would delete: {p.relative_to(lake)}" for p in (old, stray, old_manifest)
    )
    assert old.exists() and stray.exists()
    applied = runner.invoke(app, ["lake", "vacuum", "--lake", str(lake), "--retain", "0", "--apply"])
    assert applied.exit_code == 0 and "3 files deleted" in applied.output
    assert not old.exists() and not stray.exists() and new.exists()
    assert Lake(lake).table("picks", columns=["pick_id"]).num_rows == 1  # the latest snapshot is whole
    assert read_snapshot(lake).files("picks") == [new]
