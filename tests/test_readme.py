"""The README as a front door: short, its facts the code's (the dependency rule, the exit codes, the
demo's sizes), its links resolved, and its library example run as printed."""

from __future__ import annotations

import importlib
import importlib.util
import re
from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

import pickeval
from pickeval.cli import app
from pickeval.errors import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_LOCKED,
    EXIT_OK,
    EXIT_USAGE,
    ConfigError,
    FormatVersionError,
    LakeError,
    LakeLockedError,
    LogReadError,
    ModelError,
    exit_code,
)
from pickeval.models.checkpoint import ModelNotFoundError, OutputExistsError
from pickeval.schemas.version import FORMAT_VERSION_KEY
from tests.support.examples import PAGES, ROOT, examples, run_examples
from tests.test_layers import PACKAGE, RULE

if TYPE_CHECKING:
    from pathlib import Path
    from types import ModuleType

README = ROOT / "README.md"
MAX_LINES = 200


def _text(page: Path) -> str:
    """The page with its line breaks as spaces, so that a fact reads the same wherever it wraps."""
    return " ".join(page.read_text().split())


def _section(heading: str) -> list[str]:
    """The lines of the README's section ``heading`` (up to the next heading of any level)."""
    lines = README.read_text().splitlines()
    start = lines.index(heading) + 1
    end = next((k for k in range(start, len(lines)) if lines[k].startswith("#")), len(lines))
    return lines[start:end]


def test_the_readme_stays_a_front_door() -> None:
    """At most 200 lines; what it is, then the two commands and the tour, before any detail."""
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_LINES, (
        f"README.md has {len(lines)} lines; move detail to docs/ (limit {MAX_LINES})"
    )
    sections = [line for line in lines if line.startswith("## ")]
    assert sections[:2] == ["## Two commands", "## A tour of the CLI"], sections


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_link_of_the_readme_and_the_docs_pages_resolves() -> None:
    broken = []
    for page in PAGES:
        path = ROOT / page
        for target in re.findall(r"\]\(([^)\s]+)\)", path.read_text()):
            if re.match(r"[a-z]+://", target):
                continue
            file, _, anchor = target.partition("#")
            linked = (path.parent / file).resolve() if file else path
            if not linked.exists():
                broken.append(f"{page}: {target} (no such file)")
            elif anchor and linked.suffix == ".md":
                headings = [
                    line.lstrip("#") for line in linked.read_text().splitlines() if line.startswith("#")
                ]
                if anchor not in {_slug(h) for h in headings}:
                    broken.append(f"{page}: {target} (no such heading)")
    assert not broken, broken


def _layout_rows() -> dict[str, tuple[str, set[str]]]:
    """The README's layout table: layer -> (the path it names, the layers it may import)."""
    rows: dict[str, tuple[str, set[str]]] = {}
    for line in _section("## Layout and the dependency rule"):
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[0].startswith("`") or cells[0] == "`pickeval/`":
            continue
        path = cells[0].strip("`")
        layer = "pickeval" if path == "__init__.py" else path.removesuffix("/").removesuffix(".py")
        rows[layer] = (path, set(re.findall(r"`([a-z_]+)`", cells[2])))
    return rows


def test_the_layout_table_is_the_dependency_rule() -> None:
    """The table the README shows is the rule tests/test_layers.py enforces, row for row."""
    rows = _layout_rows()
    assert {layer: imports for layer, (_, imports) in rows.items()} == {
        layer: allowed for layer, allowed in RULE.items() if layer != "_version"
    }
    missing = [
        path
        for path, _ in rows.values()
        if (path.endswith("/") and not (PACKAGE / path).is_dir())
        or (path.endswith(".py") and not (PACKAGE / path).is_file())
    ]
    assert not missing, f"the layout names folders the package lacks: {missing}"


def test_the_exit_codes_are_the_ones_the_cli_gives() -> None:
    paragraph = " ".join(" ".join(_section("### Exit codes")).split())
    stated = {int(code): text.strip() for code, text in re.findall(r"(?:^|; )(\d+) ([^;(]+)", paragraph)}
    assert stated == {
        EXIT_OK: "done",
        EXIT_FAILED: "the work failed",
        EXIT_USAGE: "bad usage or configuration",
        EXIT_LOCKED: "the lake is locked by another run",
        EXIT_INTERRUPTED: "interrupted",
    }
    # The families behind the words: a setting is usage, a locked lake 3, what failed to read or load 1.
    assert exit_code(ConfigError("x")) == EXIT_USAGE
    assert exit_code(LakeLockedError("x")) == EXIT_LOCKED
    for failed in (LogReadError("x"), LakeError("x"), FormatVersionError("x"), ModelError("x")):
        assert exit_code(failed) == EXIT_FAILED
    assert exit_code(ModelNotFoundError("x")) == exit_code(OutputExistsError("x")) == EXIT_USAGE
    refused = CliRunner().invoke(
        app, ["simulate", "--config", "no-such-cell.toml", "--scenes", "1", "--out", "x"]
    )
    assert refused.exit_code == EXIT_USAGE
    assert refused.output.startswith("error: ") and len(refused.output.strip().splitlines()) == 1


def _demo_module() -> ModuleType:
    """Where the demo's plans live: the demo layer once it has a module of its own, else the CLI's."""
    name = "pickeval.demo" if importlib.util.find_spec("pickeval.demo") else "pickeval.cli.demo"
    return importlib.import_module(name)


def test_the_demo_is_described_as_the_code_runs_it() -> None:
    demo = _demo_module()
    readme, models = _text(README), _text(ROOT / "docs" / "models.md")
    words = {8: "eight", 9: "nine", 10: "ten", 7: "seven", 6: "six"}
    assert f"then {words.get(demo.STEPS, str(demo.STEPS))} numbered steps" in readme
    assert f"--quick` runs the same path on {demo.QUICK.scenes} scenes per cell" in readme
    assert f"--quick` runs the same path on {demo.QUICK.scenes} scenes per cell" in models
    assert f"two item-picking cells ({demo.FULL.scenes} scenes each)" in models


def test_the_library_example_runs_as_printed(tmp_path: Path) -> None:
    """The README's Python block, run as a script in an empty folder: simulate to report and reeval."""
    (example,) = [e for e in examples("README.md") if e.role == "python"]
    missing = sorted(set(re.findall(r"\bpickeval\.(\w+)", example.text)) - set(pickeval.__all__))
    if "scan(" in example.text and not hasattr(pickeval.Lake, "scan"):
        missing.append("Lake.scan")
    if missing:
        pytest.skip(f"the library face (issue 19) does not have {missing} yet")
    (ran,) = run_examples([example], tmp_path)
    out = tmp_path / "out"
    assert (out / "report.html").is_file() and (out / "models" / "leaderboard.html").is_file()
    assert "picker" in ran.stdout and "oracle" in ran.stdout


def test_the_benchmarks_page_names_what_make_bench_runs() -> None:
    makefile = (ROOT / "Makefile").read_text()
    target = makefile[makefile.index("\nbench:") :].split("\n\n")[0]
    run_by_make = re.findall(r"bench/(\w+\.py)", target)
    page = _text(ROOT / "docs" / "benchmarks.md")
    listed = page[page.index("`make bench` runs") :].split(";")[0]
    assert re.findall(r"`(\w+\.py)`", listed) == run_by_make
    scripts = sorted(p.name for p in (ROOT / "bench").glob("*.py") if not p.name.startswith("_"))
    assert [name for name in scripts if name not in page] == []


def _resolves(dotted: str) -> bool:
    """Whether ``pickeval.a.b`` names a module, or a name in one, of this pickeval."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            found: object = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        try:
            for name in parts[k:]:
                found = getattr(found, name)
        except AttributeError:
            return False
        return True
    return False


def _points_at_nothing(token: str) -> bool:
    """A path of the checkout that does not exist, or a dotted pickeval name that does not resolve."""
    if re.fullmatch(r"(pickeval|tests|bench|docs)/[\w/.\-]*", token):
        return not (ROOT / token.rstrip("/")).exists()
    match = re.fullmatch(r"(pickeval(?:\.\w+)+)(\(.*\))?", token)
    if match is None or match.group(1) == FORMAT_VERSION_KEY.decode():  # a key in each file's metadata
        return False
    return not _resolves(match.group(1))


def test_every_path_and_name_the_pages_give_exists() -> None:
    """A moved module or a renamed function leaves no page pointing at nothing."""
    stale = [
        f"{page}: {token}"
        for page in PAGES
        for token in re.findall(r"`([^`\s]+)`", (ROOT / page).read_text())
        if _points_at_nothing(token)
    ]
    assert not stale, stale
