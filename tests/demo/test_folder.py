"""The demo refuses, before any work, an ``--out`` folder it must not work in (`pickeval.demo.folder`)."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.demo.folder import MARKER, claim_folder
from pickeval.demo.plan import QUICK
from pickeval.errors import EXIT_FAILED, EXIT_USAGE, ConfigError, FormatVersionError
from pickeval.lake.layout import MANIFEST_FILE

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


def test_a_new_or_empty_folder_is_claimed_and_its_plan_recorded(tmp_path: Path) -> None:
    claim_folder(tmp_path / "new", QUICK)
    recorded = json.loads((tmp_path / "new" / MARKER).read_text())
    assert recorded == {"format_version": 1, "scenes": QUICK.scenes, "cells": QUICK.cells, "quick": True}
    (tmp_path / "empty").mkdir()
    claim_folder(tmp_path / "empty", QUICK)
    claim_folder(tmp_path / "new", QUICK)  # the same demo again: its own folder


def test_a_folder_with_other_things_is_refused_and_left_untouched(tmp_path: Path) -> None:
    out = tmp_path / "project"
    (out / "logs").mkdir(parents=True)
    (out / "logs" / "mine.mcap").write_bytes(b"the user's own log")
    (out / "notes.txt").write_text("keep")
    result = runner.invoke(app, ["demo", "--quick", "--out", str(out)])
    assert result.exit_code == EXIT_USAGE
    assert f"--out {out}: not empty and not a demo's folder (it holds notes.txt)" in result.output
    assert (out / "logs" / "mine.mcap").read_bytes() == b"the user's own log"  # nothing deleted
    assert not (out / MARKER).exists()
    # demo-made names alone, without the record, are refused too: logs/ would be replaced
    (out / "notes.txt").unlink()
    with pytest.raises(ConfigError, match=f"holds logs but no {MARKER}"):
        claim_folder(out, QUICK)
    assert (out / "logs" / "mine.mcap").exists()


def test_a_folder_of_a_demo_of_another_size_is_refused(tmp_path: Path) -> None:
    claim_folder(tmp_path, QUICK)
    bigger = QUICK.with_scenes(QUICK.scenes * 2)
    with pytest.raises(ConfigError, match=f"a demo of 2 cells x {QUICK.scenes} scenes wrote it") as err:
        claim_folder(tmp_path, bigger)
    assert f"this one plans 2 x {bigger.scenes}" in str(err.value)


def test_a_damaged_or_future_record_is_refused(tmp_path: Path) -> None:
    (tmp_path / MARKER).write_text("{not json")
    with pytest.raises(ConfigError, match=f"{MARKER}: not a demo record"):
        claim_folder(tmp_path, QUICK)
    (tmp_path / MARKER).write_text(json.dumps({"format_version": 99, "scenes": 1}))
    with pytest.raises(ConfigError, match="format_version 99, this pickeval writes 1"):
        claim_folder(tmp_path, QUICK)


def test_a_demo_folder_whose_lake_is_of_another_format_is_refused_before_simulating(tmp_path: Path) -> None:
    claim_folder(tmp_path, QUICK)
    (tmp_path / "lake" / "scenes").mkdir(parents=True)
    (tmp_path / "lake" / MANIFEST_FILE).write_bytes(b"")  # the format-4 commit record
    with pytest.raises(FormatVersionError, match="lake migrate"):
        claim_folder(tmp_path, QUICK)
    result = runner.invoke(app, ["demo", "--quick", "--out", str(tmp_path)])
    assert result.exit_code == EXIT_FAILED and "lake migrate" in result.output
    assert not (tmp_path / "logs").exists()  # refused before the first step
