"""docs/analysts.md runs as printed, through the command line, on a lake like the demo's.

Every ```sql block is saved as a file and run with ``pickeval sql --lake demo-out/lake -f FILE`` (the
way the guide says to run it); every ```sh block runs through bash with ``pickeval`` on PATH, in a
folder where ``demo-out/lake`` is the lake, as after ``pickeval demo``. Each must exit 0 and answer
rows that are mostly values: the guide once returned no rows or NULLs silently on the demo's lake,
because it named the split ``default`` (the demo's is another) and kept state between invocations.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import typer.main
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.demo import FULL, QUICK
from pickeval.evaluate.run import EvaluationOptions, evaluate_models
from pickeval.lake import Lake
from pickeval.models import train_shallow
from pickeval.splits import make_split
from tests.support.model_lake import COPIED, FAST, copy_lake, shared

GUIDE = Path(__file__).resolve().parents[2] / "docs" / "analysts.md"
REPO = Path(__file__).resolve().parents[2]
runner = CliRunner()
DEMO_SPLIT = QUICK.split_name  # the quick demo's split by blocks; the full demo's is FULL.split_name


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", GUIDE.read_text(), flags=re.DOTALL)


@pytest.fixture(scope="session")
def demo_like_lake(sim_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the suite's lake split by the quick demo's rule under its split name, with a shallow
    model and the oracle evaluated against the picker (the demo's steps 5 to 7, on fewer scenes)."""

    def make() -> Path:
        root = tmp_path_factory.mktemp("demo-like")
        lake = copy_lake(sim_lake, root / "lake", tables=COPIED)
        make_split(Lake(lake), name=DEMO_SPLIT, rule=QUICK.rule)
        checkpoint = root / "models" / "shallow"
        train_shallow(lake, split=DEMO_SPLIT, out=checkpoint, config=FAST)
        options = EvaluationOptions(n_replicates=100)
        evaluate_models(lake, [checkpoint, "oracle"], split=DEMO_SPLIT, options=options)
        return lake

    return shared("demo-like", make)


@pytest.fixture
def workdir(demo_like_lake: Path, tmp_path: Path) -> Path:
    (tmp_path / "demo-out").mkdir()
    (tmp_path / "demo-out" / "lake").symlink_to(demo_like_lake)
    return tmp_path


def _mostly_values(rows: list[dict[str, object]]) -> bool:
    cells = [v for row in rows for v in row.values()]
    return bool(rows) and sum(v is not None for v in cells) > len(cells) / 2


def test_the_guide_names_no_split_and_keeps_no_state_between_blocks() -> None:
    assert DEMO_SPLIT != "default"
    for block in _blocks("sql"):
        assert "'default'" not in block and DEMO_SPLIT not in block and FULL.split_name not in block, block
        assert "getvariable" not in block, block  # a variable does not survive between invocations
    assert len(_blocks("sql")) >= 10 and len(_blocks("sh")) >= 2


def test_every_sql_block_runs_as_printed(workdir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(workdir)
    for number, block in enumerate(_blocks("sql")):
        Path("query.sql").write_text(block)
        shown = runner.invoke(app, ["sql", "--lake", "demo-out/lake", "-f", "query.sql"])
        assert shown.exit_code == 0, (number, block, shown.output)
        result = runner.invoke(
            app, ["sql", "--lake", "demo-out/lake", "-f", "query.sql", "--format", "json", "--max-rows", "0"]
        )
        assert result.exit_code == 0, (number, block, result.output)
        assert _mostly_values(json.loads(result.output)), (number, block, result.output)


def test_every_shell_block_runs_as_printed(workdir: Path) -> None:
    bin_dir = workdir / "bin"
    bin_dir.mkdir()
    wrapper = bin_dir / "pickeval"
    wrapper.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m pickeval.cli "$@"\n')
    wrapper.chmod(0o755)
    env = {
        **os.environ,
        "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
        "PYTHONPATH": os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p),
    }
    for block in _blocks("sh"):
        done = subprocess.run(
            ["bash", "-euo", "pipefail", "-c", block],
            cwd=workdir,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        assert done.returncode == 0, (block, done.stdout, done.stderr)
        assert "error:" not in done.stderr, (block, done.stderr)
        assert done.stdout.strip(), block
        for command in re.findall(r"^pickeval .*$", block, flags=re.MULTILINE):
            assert "--lake demo-out/lake" in command, command


def _doc_command_lines() -> list[tuple[str, str]]:
    """Every inline `pickeval ...` of docs/*.md, with its optional ``[...]`` parts left out."""
    found = []
    for page in sorted((REPO / "docs").glob("*.md")):
        for span in re.findall(r"`(pickeval [^`]+)`", page.read_text()):
            found.append((page.name, " ".join(re.sub(r"\[[^\]]*\]", "", span).split())))
    return found


def test_every_command_line_of_the_docs_parses() -> None:
    """A command line shown in the docs has no unknown option and no word too many (``--models A B``
    had one: an option takes one value, so the docs say ``--models A --models B``)."""
    root = typer.main.get_command(app)
    lines = _doc_command_lines()
    assert any("--models" in line for _, line in lines)
    for page, line in lines:
        words = shlex.split(line)[1:]
        command: Any = root
        path = ["pickeval"]
        while getattr(command, "commands", None) and words and words[0] in command.commands:
            path.append(words[0])
            command = command.commands[words.pop(0)]
        try:
            command.make_context(" ".join(path), words)
        except Exception as err:
            # A value left out or a placeholder (`--config`, `--replicates N`) is prose; an option that
            # does not exist, or a word too many, is a command line that fails as printed.
            if type(err).__name__ == "NoSuchOption" or "unexpected extra argument" in str(err):
                pytest.fail(f"{page}: {line!r} does not parse: {err}")
