"""Issue 20, N14: `--watch` ended on any error but the lock (a traceback, rc 1). A watch now outlives
every error of one pass (one line each, the next pass runs) and ends only when interrupted; an
interval that is not a finite positive number is refused by the library as by the command, and so is
a settle wait that is not a finite duration.
"""

from __future__ import annotations

import math
import shutil
from typing import TYPE_CHECKING, Any

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE, ConfigError, LakeLockedError
from pickeval.evaluate import EvaluationOptions
from pickeval.reeval import PassInterrupted, WatchLog, watch
from pickeval.reeval.job import reevaluate

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.reeval import ReevalResult

runner = CliRunner()
QUICK = EvaluationOptions(n_replicates=50)


def test_a_watch_outlives_every_error_of_one_pass_and_ends_only_when_interrupted(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tree = tmp_path / "checkpoints"
    shutil.copytree(shallow_checkpoint, tree / "good")
    real = reevaluate
    failures: list[BaseException] = [
        LakeLockedError("the lake is locked by pickeval ingest"),
        ConfigError("--split 'default': no such split yet"),
        RuntimeError("a bug in one pass\nwith a second line"),
    ]

    def unlucky(*args: Any, **kwargs: Any) -> ReevalResult:
        if failures:
            raise failures.pop(0)
        return real(*args, **kwargs)

    monkeypatch.setattr("pickeval.reeval.watching.reevaluate", unlucky)
    lines: list[str] = []
    log = WatchLog(lines.append)
    passes: list[ReevalResult] = []

    def on_pass(result: ReevalResult) -> None:
        passes.append(result)
        log.finished(result)

    watch(
        lake_copy,
        tree,
        interval_s=0.01,
        passes=4,
        on_pass=on_pass,
        on_error=log.skipped,
        options=QUICK,
        settle_s=0,
    )
    skipped = [line.split(" ", 1)[1] for line in lines if " skipped: " in line]
    assert skipped == [
        "pass 1 skipped: the lake is locked by pickeval ingest",
        "pass 2 skipped: --split 'default': no such split yet",
        "pass 3 skipped: RuntimeError: a bug in one pass with a second line",
    ]
    assert len(passes) == 1 and [o.status for o in passes[0].new] == ["evaluated"]

    def interrupted(*args: Any, **kwargs: Any) -> ReevalResult:
        raise PassInterrupted(15, "SIGTERM: the pass stopped after 0 of 1 new checkpoints")

    monkeypatch.setattr("pickeval.reeval.watching.reevaluate", interrupted)
    with pytest.raises(PassInterrupted):
        watch(lake_copy, tree, interval_s=0.01, passes=3, on_error=log.skipped)


@pytest.mark.parametrize("interval", [math.nan, math.inf, 0.0, -5.0])
def test_a_watch_interval_must_be_finite_and_positive(tmp_path: Path, interval: float) -> None:
    with pytest.raises(ConfigError, match="--interval"):
        watch(tmp_path, tmp_path, interval_s=interval, passes=1)


@pytest.mark.parametrize("settle", ["nan", "inf", "-1s"])
def test_a_settle_wait_must_be_a_finite_duration(lake_copy: Path, tmp_path: Path, settle: str) -> None:
    args = ["reeval", "--lake", str(lake_copy), "--checkpoints", str(tmp_path), "--settle", settle]
    refused = runner.invoke(app, args)
    assert refused.exit_code == EXIT_USAGE and f"--settle {settle!r}" in refused.output
