"""Errors as promised: every refusal a person can reach is a `PickevalError` family error, and the CLI
gives it as one ``error:`` line with the exit code of its family (2 for a usage mistake)."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

import pickeval
from pickeval.cli import app
from pickeval.cli._app import command
from pickeval.errors import (
    EXIT_FAILED,
    EXIT_USAGE,
    ConfigError,
    LakeError,
    ModelError,
    PickevalError,
    exit_code,
)
from pickeval.lake import Lake
from pickeval.metrics import roc_auc_score
from pickeval.metrics.errors import MetricError
from pickeval.models import predict
from pickeval.models.checkpoint import ModelNotFoundError, OutputExistsError
from pickeval.reports.errors import ReportError
from pickeval.reports.write import ReportWriteError

PACKAGE = Path(pickeval.__file__).parent
runner = CliRunner()

# --- no bare ValueError / TypeError / KeyError where a person can reach it ----------------------------

BARE = {"ValueError", "TypeError", "KeyError"}
# (module, enclosing function, exception) -> why no user input can reach it: each is a programming
# error of a caller inside pickeval (or of a config class definition), never a refusal of user input.
ALLOWED: dict[tuple[str, str, str], str] = {
    ("config/loader.py", "load_config", "TypeError"): "called with a non-dataclass type or source by code",
    ("config/loader.py", "_optional_arm", "TypeError"): "a config class declares an unsupported union",
    ("config/loader.py", "_convert_scalar", "TypeError"): "a config class declares an unsupported type",
    ("config/toml_text.py", "to_dict", "TypeError"): "called with a non-dataclass by code",
    ("config/toml_text.py", "toml_value", "TypeError"): "configs hold only checked TOML values",
    ("engine.py", "run", "ValueError"): "callers pass one progress bar per task",
    ("evaluate/policy_rows.py", "PolicyEvaluationRun.row", "KeyError"): "a lookup of the rows a run writes",
    ("evaluate/result.py", "EvaluationRun.metric", "KeyError"): "a lookup of metrics every run writes",
    ("features/crops.py", "square_window", "ValueError"): "boxes come from non-empty target masks",
    ("ingest/decode.py", "decode_image", "ValueError"): "roles come from the topic map's image bindings",
    ("models/deep/inputs.py", "crop_arrays", "ValueError"): "the deep config refuses unknown modalities",
    ("models/deep/normalise.py", "normalise_rgb", "ValueError"): "crops are RGB arrays pickeval decoded",
    ("reports/content.py", "Table.__post_init__", "ValueError"): "report tables are built by pickeval",
    ("schemas/typestore.py", "earlier_typestore", "ValueError"): "revisions come from a loop over known ones",
    ("schemas/typestore.py", "typestore_for", "ValueError"): "ROS versions come from the log readers",
    ("sim/bag_splits.py", "merged_metadata", "ValueError"): "the log writer always has one split",
}


def _bare_raises() -> set[tuple[str, str, str]]:
    found: set[tuple[str, str, str]] = set()
    for path in sorted(PACKAGE.rglob("*.py")):
        module = path.relative_to(PACKAGE).as_posix()

        def walk(node: ast.AST, scope: tuple[str, ...], module: str = module) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    walk(child, (*scope, child.name))
                    continue
                if isinstance(child, ast.Raise) and child.exc is not None:
                    exc = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
                    if isinstance(exc, ast.Name) and exc.id in BARE:
                        found.add((module, ".".join(scope), exc.id))
                walk(child, scope)

        walk(ast.parse(path.read_text(encoding="utf-8")), ())
    return found


def test_no_bare_builtin_error_outside_the_allow_list() -> None:
    found = _bare_raises()
    unexplained = sorted(found - ALLOWED.keys())
    assert not unexplained, (
        "raise a PickevalError family error (pickeval.errors) where a person can reach it, or add "
        f"the site to ALLOWED with the reason it cannot be reached: {unexplained}"
    )
    stale = sorted(ALLOWED.keys() - found)
    assert not stale, f"allow-list entries without their raise any more: {stale}"


def test_no_command_maps_errors_to_exit_codes_by_hand() -> None:
    """The one decorator of ``cli/_app.py`` turns families into exit codes; a command that catches an
    error only to print it and raise ``typer.Exit`` would give it a second, diverging mapping."""
    by_hand = []
    for path in sorted((PACKAGE / "cli").glob("*.py")):
        if path.name == "_app.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ExceptHandler):
                for inner in ast.walk(node):
                    if isinstance(inner, ast.Raise) and "Exit" in ast.unparse(inner.exc or inner):
                        by_hand.append(f"{path.name}:{inner.lineno}")
    assert not by_hand, f"raise a PickevalError family error instead of typer.Exit in: {by_hand}"


def test_every_error_class_of_the_package_is_in_a_family() -> None:
    bases: dict[str, list[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef):
                bases[node.name] = [b.id if isinstance(b, ast.Name) else ast.unparse(b) for b in node.bases]

    def family(name: str) -> bool:
        return name == "PickevalError" or any(family(b) for b in bases.get(name, []))

    # Signals caught inside their own module, never raised to a caller.
    internal = {"_NoFooter", "TrainingStopped"}
    errors = {n for n, b in bases.items() if n.endswith("Error") or "Exception" in b}
    loose = sorted(n for n in errors - internal if not family(n))
    assert not loose, f"error classes outside every PickevalError family: {loose}"
    assert issubclass(ReportWriteError, ReportError)


def test_metric_errors_keep_the_scikit_learn_face() -> None:
    with pytest.raises(ValueError, match="needs both classes") as caught:
        roc_auc_score(np.ones(4), np.linspace(0, 1, 4))
    assert isinstance(caught.value, MetricError) and isinstance(caught.value, PickevalError)


def test_usage_refusals_of_a_layer_exit_with_usage() -> None:
    for usage in (ModelNotFoundError("x"), OutputExistsError("x")):
        assert exit_code(usage) == EXIT_USAGE and isinstance(usage, ModelError)
    assert exit_code(ModelError("x")) == EXIT_FAILED
    assert exit_code(ReportWriteError("x")) == EXIT_FAILED


# --- the CLI: one line on stderr, the family's exit code ----------------------------------------------


def _one_line(args: list[str], code: int) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == code, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "╭" not in result.output and "Traceback" not in result.output
    return lines[0]


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["--replicates", "1"], "error: --replicates: 1 is below the minimum 2"),
        (["--acceptance", "abc"], "error: --acceptance: 'abc' is not a number"),
        (["--replicates", "many"], "error: --replicates: 'many' is not a whole number"),
        (["--rol", "test"], "error: no such option --rol (did you mean "),
        (["oracle"], "error: got unexpected extra argument(s) (oracle)"),
    ],
)
def test_option_mistakes_are_one_line(tmp_path: Path, args: list[str], line: str) -> None:
    given = _one_line(["evaluate", "--lake", str(tmp_path), "--models", "picker", *args], EXIT_USAGE)
    assert given.startswith(line)


def test_missing_options_and_commands_are_one_line() -> None:
    assert _one_line(["evaluate"], EXIT_USAGE).startswith("error: --lake: missing option")
    assert _one_line(["inspect"], EXIT_USAGE).startswith("error: PATHS: missing argument")
    assert "evaluate" in _one_line(["evaluat"], EXIT_USAGE)


def test_a_message_quoting_several_lines_is_still_one_line() -> None:
    tool = typer.Typer()

    @tool.command()
    @command
    def fail() -> None:
        raise ModelError("m: cannot be loaded (native error:\n  at frame 1\n\n  at frame 2); retrain it")

    result = runner.invoke(tool, [])
    assert result.exit_code == EXIT_FAILED
    assert result.stderr == "error: m: cannot be loaded (native error: at frame 1 at frame 2); retrain it\n"


def test_inspect_of_a_missing_file_says_error(tmp_path: Path) -> None:
    missing = tmp_path / "nope.mcap"
    assert _one_line(["inspect", str(missing)], EXIT_FAILED) == f"error: {missing}: no such file or directory"


def _young_lake(tmp_path: Path) -> Path:
    """A lake with a table folder and no rows yet: a folder that is no lake is refused before options."""
    (tmp_path / "picks").mkdir()
    return tmp_path


def test_split_refusals_name_the_options_not_the_class(tmp_path: Path) -> None:
    _young_lake(tmp_path)
    for args in (["--strategy", "time"], ["--strategy", "cell"], ["--shares", "0.5,0.5,0.5"]):
        line = _one_line(["split", "--lake", str(tmp_path), *args], EXIT_USAGE)
        assert "SplitRule" not in line and line.startswith("error: command line: ")
    line = _one_line(["split", "--lake", str(tmp_path), "--strategy", "time"], EXIT_USAGE)
    assert "--test-from" in line


def test_option_conflicts_name_the_options_not_the_class(tmp_path: Path) -> None:
    lake = _young_lake(tmp_path)
    args = ["evaluate", "--lake", str(lake), "--models", "picker", "--acceptance", "0.8"]
    line = _one_line([*args, "--baseline-threshold", "0.5"], EXIT_USAGE)
    assert line.startswith("error: command line: give acceptance (--acceptance) or baseline_threshold")
    assert "EvaluationOptions" not in line and line.endswith("(--baseline-threshold), not both")


def test_hand_checked_options_are_one_line(tmp_path: Path) -> None:
    line = _one_line(
        ["simulate", "--config", "item-cell.toml", "--scenes", "1", "--out", str(tmp_path), "--format", "x"],
        EXIT_USAGE,
    )
    assert line == "error: --format 'x': choose one of ros2-mcap, ros2-sqlite3, ros1"
    line = _one_line(["export", str(tmp_path), "--topics", "/a", "--out", str(tmp_path), "--start", "x"], 2)
    assert line.startswith("error: --start 'x' is not ISO 8601")
    assert _one_line(["features"], EXIT_USAGE).startswith("error: --lake is required")


def test_an_unwritable_export_folder_is_one_line(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    args = ["simulate", "--config", "item-cell.toml", "--scenes", "1", "--out", str(logs)]
    assert runner.invoke(app, args).exit_code == 0
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    out = blocker / "export"
    line = _one_line(["export", str(logs), "--topics", "/picking/attempt", "--out", str(out)], EXIT_FAILED)
    assert line.startswith(f"error: {out}: cannot create the output folder (") and "--out" in line


def test_unwritable_output_folders_are_refused_before_the_work(sim_lake: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    args = ["simulate", "--config", "item-cell.toml", "--scenes", "1", "--out", str(blocker / "logs")]
    result = runner.invoke(app, args)
    assert result.exit_code == EXIT_FAILED and "Traceback" not in result.output
    assert result.stderr.strip().splitlines()[-1].startswith(f"error: {blocker / 'logs'}/item-cell")
    out = blocker / "model"
    args = ["train", "shallow", "--lake", str(sim_lake), "--split", "default", "--out", str(out)]
    line = _one_line(args, EXIT_FAILED)
    assert line.startswith(f"error: {out}: cannot be created in {blocker} (") and "writable --out" in line


def test_a_role_without_its_split_is_refused(tmp_path: Path) -> None:
    _young_lake(tmp_path)
    line = _one_line(["predict", "--lake", str(tmp_path), "--model", "picker", "--role", "test"], EXIT_USAGE)
    assert line.startswith("error: --role test: a role belongs to a split; give --split too")


def test_model_not_found_and_output_not_empty_are_usage_errors(sim_lake: Path, tmp_path: Path) -> None:
    missing = tmp_path / "no-model"
    line = _one_line(["evaluate", "--lake", str(sim_lake), "--models", str(missing)], EXIT_USAGE)
    assert str(missing) in line and "checkpoint folder" in line
    out = tmp_path / "taken"
    out.mkdir()
    (out / "notes.txt").write_text("earlier work")
    args = ["train", "shallow", "--lake", str(sim_lake), "--split", "default", "--out", str(out)]
    line = _one_line(args, EXIT_USAGE)
    assert line == f"error: {out}: not empty; pass a new folder for the checkpoint (--out)"
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


# --- a failed ingest leaves no new lake; unknown tables name the known ones ---------------------------


def test_a_failed_ingest_removes_the_lake_folder_it_created(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    new = tmp_path / "new-lake"
    assert runner.invoke(app, ["ingest", str(tmp_path / "typo"), "--lake", str(new)]).exit_code == EXIT_FAILED
    assert not new.exists()
    result = runner.invoke(app, ["ingest", str(logs), "--lake", str(new)])
    assert result.exit_code == EXIT_FAILED
    assert result.stderr.splitlines()[-1].startswith(f"error: no logs found under {logs}; pass ")
    assert not new.exists()
    (logs / "broken.mcap").write_bytes(b"not a log at all")
    assert runner.invoke(app, ["ingest", str(logs), "--lake", str(new)]).exit_code == EXIT_FAILED
    assert not new.exists()
    kept = tmp_path / "kept"  # a folder the user made stays, whatever happened inside
    kept.mkdir()
    assert runner.invoke(app, ["ingest", str(logs), "--lake", str(kept)]).exit_code == EXIT_FAILED
    assert kept.is_dir()


def test_unknown_and_unwritten_tables_are_lake_errors(lake_copy: Path) -> None:
    lake = Lake(lake_copy)
    with pytest.raises(LakeError, match=r"no table 'pick'; the tables are scenes, .*predictions"):
        lake.table("pick")
    with pytest.raises(LakeError, match=r"no table 'pick'; the tables are scenes, .*predictions"):
        lake.scan("pick")
    with pytest.raises(LakeError, match=r"'predictions' is not written yet; run `pickeval predict"):
        lake.table("predictions")
    with pytest.raises(LakeError, match=r"'evaluations' is not written yet; run `pickeval evaluate"):
        lake.table("evaluations")
    predict(lake, "picker")
    rows = lake.table("predictions")
    assert rows.num_rows == lake.table("picks").num_rows > 0
    assert isinstance(ConfigError("x"), ValueError)  # the config family keeps its ValueError face
