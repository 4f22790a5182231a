"""tools/mutation.py's bookkeeping, on mutmut result files written here: the verdicts a recheck keeps,
the table's counts with classified survivors, the configuration each module is run with."""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from types import ModuleType

TOOL = Path(__file__).resolve().parents[2] / "tools" / "mutation.py"


@pytest.fixture(scope="module")
def tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location("pickeval_mutation_tool", TOOL)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def write_meta(repo: Path, module: str, codes: dict[str, int | None]) -> Path:
    meta = repo / "mutants" / (module + ".meta")
    meta.parent.mkdir(parents=True, exist_ok=True)
    meta.write_text(json.dumps({"exit_code_by_key": codes, "hash_by_function_name": {"x_f": "abc"}}))
    return meta


def test_the_table_counts_kills_survivors_classified_ones_and_unchecked(
    tool: ModuleType, tmp_path: Path
) -> None:
    name = "pickeval.metrics.m.x_f__mutmut_"
    write_meta(
        tmp_path,
        "pickeval/metrics/m.py",
        {
            **{f"{name}{i}": 1 for i in range(1, 7)},  # killed
            f"{name}7": -24,  # a timeout: killed
            f"{name}8": 0,  # survived, classified below
            f"{name}9": 0,  # survived, a gap
            f"{name}10": 33,  # no test ran it: survived
            f"{name}11": None,  # not checked yet
        },
    )
    (score,) = tool.collect(tmp_path, {f"{name}8": "dtype"})
    assert (score.mutants, score.killed, score.survived, score.unchecked) == (11, 7, 3, 1)
    assert score.equivalent == (f"{name}8",)
    assert score.gaps == (f"{name}10", f"{name}9")
    assert score.score == pytest.approx(7 / 10)
    assert score.score_without_equivalent == pytest.approx(7 / 9)
    lines = tool.table([score]).splitlines()
    assert lines[2].split() == ["pickeval/metrics/m.py", "11", "7", "3", "1", "2", "1", "70.0%", "77.8%"]
    assert lines[-1].split() == ["total", "11", "7", "3", "1", "2", "1", "70.0%", "77.8%"]


def test_a_recheck_keeps_the_kills_mutmut_reset_and_takes_its_new_verdicts(
    tool: ModuleType, tmp_path: Path
) -> None:
    before = {"a": 1, "b": 0, "c": 0, "d": -9, "e": None}
    # After a run with a new test selection: every verdict reset, then the survivors rerun.
    meta = write_meta(tmp_path, "pickeval/metrics/m.py", {"a": None, "b": 1, "c": 0, "d": None, "e": None})
    assert tool.restore_kills(tmp_path, before) == 2
    data = json.loads(meta.read_text())
    assert data["exit_code_by_key"] == {"a": 1, "b": 1, "c": 0, "d": -9, "e": None}
    assert data["hash_by_function_name"] == {"x_f": "abc"}  # the rest of mutmut's record is kept


def test_each_module_gets_its_own_selection_and_the_tests_left_out_by_full_name(tool: ModuleType) -> None:
    metrics = next(t for t in tool.TARGETS if t.name == "metrics")
    checks = metrics.selection_of("pickeval/metrics/_checks.py")
    assert checks.tests == ("tests/metrics/test_mutants_checks.py",)
    assert metrics.selection_of("pickeval/metrics/curves.py") == metrics.selection
    cfg = tool.setup_cfg(
        "pickeval/metrics/bootstrap.py", metrics.selection_of("pickeval/metrics/bootstrap.py")
    )
    assert "only_mutate=\n    pickeval/metrics/bootstrap.py\n" in cfg
    assert "    -k\n    not test_coverage_tells_a_95_from_a_90_percent_interval\n" in cfg
    assert "-k" not in tool.setup_cfg("pickeval/metrics/curves.py", metrics.selection)
    for target in tool.TARGETS:
        for module in target.modules():
            for path in target.selection_of(module).tests:
                assert (TOOL.parents[1] / path).exists(), (
                    f"{module}'s selection names {path}, which is missing"
                )


def test_modules_are_the_files_with_functions(tool: ModuleType) -> None:
    metrics = next(t for t in tool.TARGETS if t.name == "metrics")
    modules = metrics.modules()
    assert "pickeval/metrics/auc_bootstrap.py" in modules
    assert "pickeval/metrics/__init__.py" not in modules  # imports only: no mutant
    stems = [Path(m).stem for t in tool.TARGETS for m in t.modules()]
    # Each module's folder is named by its stem within its target.
    for target in tool.TARGETS:
        target_stems = [Path(m).stem for m in target.modules()]
        assert len(target_stems) == len(set(target_stems))
    assert "manifest" in stems


def test_an_unknown_module_is_refused_with_the_ones_there_are(tool: ModuleType) -> None:
    with pytest.raises(SystemExit, match=r"--modules: no module nosuch; there are .*auc_bootstrap"):
        tool.main(["--only", "metrics", "--modules", "nosuch", "--report-only"])


def test_a_class_the_survivor_file_does_not_define_is_refused(
    tool: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    listed = tmp_path / "survivors.toml"
    listed.write_text('[classes]\ndtype = "the same values"\n[survivors]\n"m.x_f__mutmut_1" = "dtyp"\n')
    monkeypatch.setattr(tool, "CLASSIFIED", listed)
    with pytest.raises(SystemExit, match=r"classified as \['dtyp'\], which \[classes\] does not define"):
        tool.classified()


def test_every_classified_survivor_names_a_defined_class(tool: ModuleType) -> None:
    assert all(isinstance(reason, str) for reason in tool.classified().values())


@pytest.mark.parametrize("ignores_sigint", [False, True])
def test_a_run_past_its_budget_is_stopped_and_reported(
    tool: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, ignores_sigint: bool
) -> None:
    """The budget's SIGINT stops mutmut; one that ignores it is killed with its workers after the grace."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "mutmut"
    trap = "trap '' INT\n" if ignores_sigint else ""
    fake.write_text(f"#!/bin/sh\n{trap}sleep 30 &\nwait $!\nsleep 30\n")
    fake.chmod(0o755)
    monkeypatch.setattr(tool.sys, "executable", str(bin_dir / "python"))
    monkeypatch.setattr(tool, "STOP_GRACE_S", 1)
    started = time.monotonic()
    assert tool.run_mutmut(tmp_path, jobs=1, names=(), budget_s=0.5) is None
    assert time.monotonic() - started < 10


def test_a_run_within_its_budget_returns_mutmut_s_status(
    tool: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "mutmut"
    fake.write_text('#!/bin/sh\n[ "$1" = run ] && [ "$PYTHONPATH" = "$PWD/mutants" ] && exit 3\nexit 9\n')
    fake.chmod(0o755)
    monkeypatch.setattr(tool.sys, "executable", str(bin_dir / "python"))
    assert tool.run_mutmut(tmp_path, jobs=1, names=("a.b.x_f__mutmut_1",), budget_s=30) == 3
    assert (tmp_path / "mutants").is_dir()


def test_the_lake_s_targets_fork_from_a_server_that_opened_no_delta_table(tool: ModuleType) -> None:
    """A forked child of a process that started delta-rs's runtime panics: every mutant would fail."""
    isolation = {t.name: t.isolation for t in tool.TARGETS}
    assert isolation == {
        "metrics": "fork",
        "splits": "forkserver",
        "manifest": "forkserver",
        "commit": "forkserver",
    }
    splits = next(t for t in tool.TARGETS if t.name == "splits")
    cfg = tool.setup_cfg("pickeval/splits/rule.py", splits.selection, isolation=splits.isolation)
    assert cfg.endswith("process_isolation=forkserver\n")
