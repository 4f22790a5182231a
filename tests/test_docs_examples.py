"""Every example of the README and of the docs pages runs as printed, through the shell, as a user
would run it (`tests/support/examples.py` says how a page marks its examples): the README's CLI tour in
an empty folder, then each page's examples on a copy of the folder the tour leaves behind."""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
from typing import TYPE_CHECKING

import pyarrow.parquet as pq
import pytest
import typer.main

from pickeval.cli import app
from pickeval.lake import Lake
from tests.support.examples import PAGES, ROOT, Ran, examples, run_examples, unmarked

if TYPE_CHECKING:
    from pathlib import Path

TORCH = all(importlib.util.find_spec(name) is not None for name in ("torch", "safetensors"))
README = "README.md"


@pytest.fixture(scope="module")
def tour(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Ran]]:
    """The README's shell examples, in order, in an empty folder (without the deep extra, its deep
    model's line is passed over); tests/test_readme.py runs its library example."""
    folder = tmp_path_factory.mktemp("tour")
    skip = () if TORCH else ("train deep",)
    return folder, run_examples(examples(README), folder, roles=("run", "file"), skip=skip)


def _command_names() -> set[str]:
    """Every command of the CLI, as a user types it (``lake check``, ``train shallow``, ...)."""
    root = typer.main.get_command(app)
    names: set[str] = set()
    for name, command in root.commands.items():  # type: ignore[attr-defined]
        children = getattr(command, "commands", None)
        names |= {f"{name} {child}" for child in children} if children else {name}
    return names


def test_every_example_says_whether_it_runs() -> None:
    unsure = [
        f"{example.where()}: {example.mark or 'no mark'}"
        for page in PAGES
        for example in examples(page)
        if unmarked(example) or (example.mark and not example.role)
    ]
    assert not unsure, f"mark these blocks (tests/support/examples.py): {unsure}"


def test_no_page_writes_a_list_option_that_typer_cannot_read() -> None:
    """``--models A B`` stops with "unexpected extra argument"; a list option is repeated."""
    crowded = re.compile(r"--models +[^-\s`]+ +[^-\s`#|]+")
    found = [
        f"{page}:{k}: {line.strip()}"
        for page in PAGES
        for k, line in enumerate((ROOT / page).read_text().splitlines(), start=1)
        if crowded.search(line)
    ]
    assert not found, found


def test_the_tour_runs_in_an_empty_folder_and_leaves_what_it_says(tour: tuple[Path, list[Ran]]) -> None:
    folder, ran = tour
    assert ran[0].command.startswith("pickeval simulate "), "the tour must start from nothing"
    lake = Lake(folder / "lake")
    failed = [row for row in lake.table("picks", columns=["label"]).column("label").to_pylist() if not row]
    assert failed, "the tour's lake holds no failed pick: nothing for a model to rank"
    assert pq.read_table(folder / "failures.parquet").num_rows == len(failed)
    assert (folder / "report.html").read_text().lstrip().lower().startswith("<!doctype html")
    assert "picker" in (folder / "report.md").read_text()
    assert (folder / "models" / "leaderboard.html").is_file()
    reeval = next(r for r in ran if r.command.startswith("pickeval reeval "))
    passed = json.loads(reeval.stdout)
    deep = {"models/deep": "evaluated", "models/deep.pretrain": "skipped"} if TORCH else {}
    assert {c["path"]: c["status"] for c in passed["checkpoints"]} == {"models/shallow": "evaluated", **deep}


def test_the_readme_tours_every_command() -> None:
    shown = {
        " ".join(command.split()[1:words])
        for example in examples(README)
        if example.role in ("run", "not run")
        for command in example.commands()
        for words in (2, 3)
    }
    missing = sorted(_command_names() - shown)
    assert not missing, f"the README's tour shows no line of: {missing}"


def test_a_failing_example_fails_the_test(tmp_path: Path) -> None:
    """The runner checks each line's exit code: a line that fails where the mark says run stops it."""
    (tmp_path / "README.md").write_text("<!-- example: run -->\n```sh\npickeval no-such-command\n```\n")
    found = examples(str(tmp_path / "README.md"))
    assert found[0].role == "run"
    with pytest.raises(AssertionError, match="expected exit 0"):
        run_examples(found, tmp_path)


def _page_runs(page: str) -> bool:
    return any(example.role in ("run", "python") for example in examples(page))


@pytest.mark.parametrize("page", [page for page in PAGES if page != README and _page_runs(page)])
def test_each_page_runs_on_the_folder_the_tour_leaves(
    page: str, tour: tuple[Path, list[Ran]], tmp_path: Path
) -> None:
    if "deep" in page and not TORCH:
        pytest.skip("the deep model's examples need the extra `deep` (torch, safetensors)")
    folder = tmp_path / "tour"
    shutil.copytree(tour[0], folder, symlinks=True)
    ran = run_examples(examples(page), folder)
    assert ran
    for refused in (r for r in ran if r.returncode != 0):
        lines = refused.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), refused.describe()
