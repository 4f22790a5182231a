"""`pickeval sql`: the query from the argument, a file or stdin; several statements on one connection;
a leading ``--`` comment; table, CSV, JSON and Markdown; a cut of rows said, never silent; and the
newest-run macros loud on a lake without an evaluation run."""

from __future__ import annotations

import csv
import io
import json
from typing import TYPE_CHECKING

import duckdb
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.sql import QueryError, connect_sql, render, run_script
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()
SCENES = 6


@pytest.fixture
def lake(tmp_path: Path) -> Path:
    write_cell_log(tmp_path / "logs" / "cell" / "bag", scenes=SCENES, start_ns=START_NS)
    ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(topic_map=any_size_map()))
    return tmp_path / "lake"


def _sql(lake: Path, *args: str, stdin: str | None = None) -> tuple[int, str, str]:
    result = runner.invoke(app, ["sql", "--lake", str(lake), *args], input=stdin)
    return result.exit_code, result.stdout, result.stderr


def test_a_file_with_comments_and_several_statements(lake: Path, tmp_path: Path) -> None:
    script = tmp_path / "q.sql"
    script.write_text(
        "-- picks per outcome, through a temporary view and a variable\n"
        "CREATE TEMP VIEW mine AS SELECT outcome_code FROM picks;\n"
        "SET VARIABLE least = 1;\n"
        "SELECT count(*) AS n FROM mine HAVING n >= getvariable('least'); -- the answer\n"
    )
    code, out, _ = _sql(lake, "-f", str(script), "--format", "json")
    assert code == 0 and json.loads(out) == [{"n": SCENES}]
    code, out, _ = _sql(lake, "--format", "json", "-", stdin=script.read_text())
    assert code == 0 and json.loads(out) == [{"n": SCENES}]
    code, out, _ = _sql(lake, "-f", "-", "--format", "json", stdin=script.read_text())
    assert code == 0 and json.loads(out) == [{"n": SCENES}]


def test_a_query_argument_may_start_with_a_comment(lake: Path) -> None:
    code, out, _ = _sql(lake, "-- how many\nSELECT count(*) AS n FROM picks", "--format", "csv")
    assert code == 0 and out == f'"n"\n{SCENES}\n'


def test_formats_and_a_cut_that_is_said(lake: Path) -> None:
    query = "SELECT pick_id, label, 1.5 AS x, NULL AS nothing FROM picks ORDER BY pick_id"
    code, out, err = _sql(lake, query, "--format", "csv", "--max-rows", "2")
    assert code == 0 and len(list(csv.reader(io.StringIO(out)))) == 3
    assert f"2 of {SCENES} rows shown" in err
    code, out, err = _sql(lake, query, "--format", "json")
    rows = json.loads(out)
    assert code == 0 and len(rows) == SCENES and err == ""
    assert rows[0]["x"] == 1.5 and rows[0]["nothing"] is None
    code, out, _ = _sql(lake, query, "--format", "markdown")
    lines = out.splitlines()
    assert code == 0 and lines[0] == "| pick_id | label | x | nothing |" and len(lines) == 2 + SCENES
    code, out, err = _sql(lake, query, "--max-rows", "3")
    assert code == 0 and out.count("│ true") + out.count("│ false") == 3
    assert f"3 of {SCENES} rows shown" in err
    code, out, err = _sql(lake, query, "--max-rows", "0")
    assert code == 0 and out.count("│ true") + out.count("│ false") == SCENES and err == ""


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--max-row", "3", "SELECT 1"], "no such option: --max-row"),
        (["SELECT 1", "SELECT 2"], "one quoted argument"),
        (["--format", "xml", "SELECT 1"], "--format 'xml'"),
        (["SELECT 1; SELEC 2"], "syntax error"),
        (["SELECT 1 AS a; SELECT nope FROM picks"], "statement 2 of 2 ('SELECT nope FROM picks')"),
        (["-- only a comment"], "holds no SQL statement"),
        ([], "give the SQL"),
        (["-f", "/nonexistent/q.sql"], "--file /nonexistent/q.sql: cannot be read"),
        (["SELECT 1", "-f", "q.sql"], "give the SQL once"),
    ],
)
def test_refusals_are_one_line_with_exit_2(lake: Path, args: list[str], message: str) -> None:
    result = runner.invoke(app, ["sql", "--lake", str(lake), *args])
    assert result.exit_code == EXIT_USAGE, result.output
    assert result.output.startswith("error: ") and result.output.count("\n") == 1, result.output
    assert message in result.output, result.output


def test_newest_run_macros_are_loud_without_a_run(lake: Path) -> None:
    con = connect_sql(lake)
    for query in ("SELECT current_split()", "SELECT run_model('shallow')", "FROM run_predictions"):
        with pytest.raises(duckdb.Error, match="no evaluation run yet"):
            con.sql(query).fetchall()
    code, _, err = _sql(lake, "SELECT current_split()")
    assert code == EXIT_USAGE and "pickeval evaluate" in err
    assert con.sql("SELECT count(*) FROM latest_run").fetchall() == [(0,)]


def test_the_library_runs_and_renders_the_same(lake: Path) -> None:
    con = connect_sql(lake)
    result = run_script(con, "CREATE TEMP VIEW v AS FROM picks; FROM v SELECT pick_id")
    assert result is not None
    rendered = render(result, fmt="json", max_rows=4)
    assert (rendered.shown, rendered.total, rendered.cut) == (4, SCENES, True)
    assert len(json.loads(rendered.text)) == 4
    assert run_script(con, "SET VARIABLE x = 1") is None
    with pytest.raises(QueryError, match="statement 1 of 2"):
        run_script(con, "SELECT * FROM nowhere; SELECT 1")


def test_csv_holds_lists_structs_and_blobs_as_text(lake: Path, tmp_path: Path) -> None:
    query = "SELECT pick_id, cup_x, {'a': 1} AS s, 'ab'::BLOB AS b, NULL::INT[] AS e FROM picks ORDER BY 1"
    code, out, _ = _sql(lake, query, "--format", "csv")
    assert code == 0, out
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == SCENES and json.loads(rows[0]["s"]) == {"a": 1} and rows[0]["b"] == "YWI="
    assert isinstance(json.loads(rows[0]["cup_x"]), list) and rows[0]["e"] == ""
    exported = tmp_path / "picks.csv"
    code, out, _ = _sql(lake, query, "--out", str(exported))
    assert code == 0 and exported.read_text().count("\n") == SCENES + 1
