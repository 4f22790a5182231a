"""Every command that takes ``--lake`` refuses a folder that is not a lake, in one line and with exit 2.

A mistyped path once gave `pickeval sql` an empty answer and exit 0. The commands are read from the
typer app, so a new command with ``--lake`` is covered; only a command that creates a lake (`ingest`)
may take a folder that is no lake yet.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
import typer.main
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE, exit_code
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake, NotALakeError
from pickeval.sql import connect_sql
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from collections.abc import Iterator

runner = CliRunner()
CREATE_A_LAKE = {("ingest",)}


def _walk(command: Any, path: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Any]]:
    subcommands = getattr(command, "commands", None)
    if subcommands:
        for name, sub in sorted(subcommands.items()):
            yield from _walk(sub, (*path, name))
    else:
        yield path, command


def _takes_lake(command: Any) -> bool:
    return any("--lake" in getattr(p, "opts", ()) for p in command.params)


LAKE_COMMANDS = [(path, cmd) for path, cmd in _walk(typer.main.get_command(app)) if _takes_lake(cmd)]


def _placeholder(param: Any, tmp_path: Path) -> str:
    annotation = param.type_descriptor.annotation
    if annotation is Path:
        return str(tmp_path / "placeholder")
    if annotation is int:
        return "2"
    if annotation is float:
        return "0.5"
    return "x"


def _command_line(path: tuple[str, ...], command: Any, lake: Path, tmp_path: Path) -> list[str]:
    """``path --lake LAKE`` and a placeholder for every other required parameter."""
    args = [*path, "--lake", str(lake)]
    for param in command.params:
        if param.name == "lake" or not param.required:
            continue
        value = _placeholder(param, tmp_path)
        args += [param.opts[0], value] if param.param_type_name == "option" else [value]
    return args


def _not_lakes(tmp_path: Path) -> dict[str, Path]:
    empty = tmp_path / "empty"
    empty.mkdir()
    rng = np.random.default_rng(19)
    random = tmp_path / "random"
    for k in range(6):
        folder = random / f"dir{rng.integers(1 << 30):x}" if k % 2 else random
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"f{rng.integers(1 << 30):x}.{('txt', 'parquet', 'bin')[k % 3]}").write_bytes(
            rng.bytes(int(rng.integers(1, 500)))
        )
    a_file = tmp_path / "lake.txt"
    a_file.write_text("not a lake")
    return {"empty": empty, "random": random, "missing": tmp_path / "missing", "file": a_file}


def test_the_lake_commands_are_found() -> None:
    found = {path for path, _ in LAKE_COMMANDS}
    assert {("sql",), ("features",), ("evaluate",), ("lake", "check"), ("ingest",)} <= found, found


@pytest.mark.parametrize(("path", "command"), LAKE_COMMANDS, ids=[" ".join(p) for p, _ in LAKE_COMMANDS])
def test_a_folder_that_is_not_a_lake_is_refused(path: tuple[str, ...], command: Any, tmp_path: Path) -> None:
    for kind, folder in _not_lakes(tmp_path).items():
        before = sorted(p.name for p in folder.rglob("*")) if folder.is_dir() else None
        result = runner.invoke(app, _command_line(path, command, folder, tmp_path))
        if path in CREATE_A_LAKE and kind != "file":
            # ingest creates a missing lake and fills a folder: refusing those would be wrong.
            assert "not a lake" not in result.output, (kind, result.output)
            continue
        assert result.exit_code == EXIT_USAGE, (kind, result.output)
        line = result.output
        assert line.startswith(f"error: --lake {folder}: ") and line.count("\n") == 1, (kind, line)
        assert "pickeval ingest" in line or path in CREATE_A_LAKE, line  # the fix
        after = sorted(p.name for p in folder.rglob("*")) if folder.is_dir() else None
        assert after == before, kind  # nothing written into the folder
        assert path in CREATE_A_LAKE or not (tmp_path / "missing").exists()


def test_a_lake_is_accepted_and_the_library_refuses_the_same(tmp_path: Path) -> None:
    write_cell_log(tmp_path / "logs" / "cell" / "bag", scenes=2, start_ns=START_NS)
    lake = tmp_path / "lake"
    ingest([tmp_path / "logs"], lake, options=IngestOptions(topic_map=any_size_map()))
    result = runner.invoke(
        app, ["sql", "--lake", str(lake), "--format", "json", "SELECT count(*) AS n FROM picks"]
    )
    assert result.exit_code == 0, result.output
    assert json.loads(result.output) == [{"n": 2}]
    assert Lake.open(lake).path == lake
    other = tmp_path / "other"
    other.mkdir()
    for folder in _not_lakes(other).values():
        with pytest.raises(NotALakeError) as caught:
            connect_sql(folder)
        assert exit_code(caught.value) == EXIT_USAGE
        assert str(folder) in str(caught.value)
