"""Threat: input that used to end in a traceback instead of the one line pickeval promises: a
``--config`` or ``--plan`` TOML of 100,000 nested arrays (``RecursionError``), ``--replicates 1``
(allowed by the command, refused by the metric deep inside), ``sql --out x.csv`` or ``--format csv``
of a column CSV cannot hold (``ArrowNotImplementedError``, and a 0-byte file left behind).

Guaranteed: each is refused before any work with one line naming the file or option, what is wrong
and what to do, exit 2; the minimum of ``--replicates`` is in ``--help``; a refused export leaves no
file.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.config import parse_toml
from pickeval.config.toml_text import MAX_TOML_DEPTH
from pickeval.errors import EXIT_USAGE, ConfigError
from pickeval.ingest.pipeline import IngestOptions, ingest
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()
DEEP = "[" * 100_000 + "]" * 100_000


def _one_line_usage(args: list[str]) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == EXIT_USAGE, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    return lines[0]


@pytest.mark.parametrize(
    "text",
    [f"seed = {DEEP}\n", f"[camera]\nfx = {DEEP}\n", "a = " + "{ b = " * 50_000 + "1" + " }" * 50_000 + "\n"],
)
def test_a_config_nested_100k_deep_is_one_line(tmp_path: Path, text: str) -> None:
    config = tmp_path / "deep.toml"
    config.write_text(text)
    line = _one_line_usage(
        ["simulate", "--config", str(config), "--scenes", "1", "--out", str(tmp_path / "o")]
    )
    assert str(config) in line and f"nested more than {MAX_TOML_DEPTH} deep" in line
    assert not (tmp_path / "o").exists()


def test_a_plan_nested_100k_deep_is_one_line(tmp_path: Path, lake: Path) -> None:
    pytest.importorskip("torch")
    plan = tmp_path / "plan.toml"
    plan.write_text(f'name = "p"\nvariants = {DEEP}\n')
    line = _one_line_usage(["ablate", "--lake", str(lake), "--plan", str(plan)])
    assert str(plan) in line and "nested more than" in line


def test_nesting_is_bounded_below_the_recursion_limit() -> None:
    ok = "a = " + "[" * (MAX_TOML_DEPTH - 1) + "]" * (MAX_TOML_DEPTH - 1)
    assert parse_toml(ok, origin="x")  # the document's table and 31 arrays
    with pytest.raises(ConfigError, match=r"^x: arrays or tables nested more than 32 deep"):
        parse_toml("a = " + "[" * MAX_TOML_DEPTH + "]" * MAX_TOML_DEPTH, origin="x")
    with pytest.raises(ConfigError, match="not valid TOML"):
        parse_toml("a = [[[", origin="x")


@pytest.mark.parametrize("command", [["evaluate"], ["reeval"], ["ablate"]])
def test_one_replicate_is_refused_at_the_command_and_the_minimum_is_in_help(
    tmp_path: Path, command: list[str]
) -> None:
    if command == ["ablate"]:
        pytest.importorskip("torch")
    need = {
        "evaluate": ["--lake", str(tmp_path), "--models", "picker"],
        "reeval": ["--lake", str(tmp_path), "--checkpoints", str(tmp_path)],
        "ablate": ["--lake", str(tmp_path), "--plan", str(tmp_path / "p.toml")],
    }[command[0]]
    line = _one_line_usage([*command, *need, "--replicates", "1"])
    assert "--replicates" in line and "minimum 2" in line
    usage = runner.invoke(app, [*command, "--help"], env={"COLUMNS": "200", "TERM": "dumb"})
    assert "replicates (at least 2)" in usage.output


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("csv-lake")
    write_cell_log(root / "logs" / "cell" / "bag", scenes=2, start_ns=START_NS)
    ingest([root / "logs"], root / "lake", options=IngestOptions(topic_map=any_size_map()))
    return root / "lake"


QUERY = "SELECT pick_id, INTERVAL 1 DAY AS waited, cup_x FROM picks"


def test_an_export_of_a_column_csv_cannot_hold_names_it_and_leaves_no_file(
    lake: Path, tmp_path: Path
) -> None:
    out = tmp_path / "x.csv"
    line = _one_line_usage(["sql", "--lake", str(lake), QUERY, "--out", str(out)])
    assert line.startswith(f"error: --out {out}: column 'waited' is month_day_nano_interval")
    assert "CAST(waited AS VARCHAR)" in line and "--format json" in line
    # Parquet cannot hold an interval either
    parquet = tmp_path / "x.parquet"
    line = _one_line_usage(["sql", "--lake", str(lake), QUERY, "--out", str(parquet)])
    assert line.startswith(f"error: --out {parquet}: column 'waited' is month_day_nano_interval")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    # a union column: CSV holds it (as JSON text), Parquet does not
    union = "SELECT union_value(k := 1) AS u"
    line = _one_line_usage(["sql", "--lake", str(lake), union, "--out", str(tmp_path / "u.parquet")])
    assert "column 'u' is sparse_union" in line and not (tmp_path / "u.parquet").exists()
    assert runner.invoke(app, ["sql", "--lake", str(lake), union, "--out", str(out)]).exit_code == 0
    # a list column exports to CSV as JSON text
    listed = runner.invoke(app, ["sql", "--lake", str(lake), "SELECT cup_x FROM picks", "--out", str(out)])
    assert listed.exit_code == 0 and out.read_text().startswith('"cup_x"\n"[0.0, ')
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.csv"]


def test_printing_a_column_csv_cannot_hold_names_it(lake: Path) -> None:
    line = _one_line_usage(["sql", "--lake", str(lake), QUERY, "--format", "csv"])
    assert line.startswith("error: --format csv: column 'waited' is month_day_nano_interval")
    result = runner.invoke(app, ["sql", "--lake", str(lake), QUERY, "--format", "json"])
    assert result.exit_code == 0
