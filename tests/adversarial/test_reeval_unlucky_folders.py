"""Issue 20, N15 and N18: what a pass costs and when it judges a folder.

N15: every pass hashed every byte of every checkpoint (a 20 GB file made a "nothing new" pass take
50 s). Files are now hashed only when their size, mtime or inode changed: the hash calls are counted.
N18: a half-copied checkpoint was judged ("the weights were changed after training") and left a
stale failed row once the copy completed; a folder whose files change across a short wait is now
left for the next pass, which evaluates the completed copy.
"""

from __future__ import annotations

import os
import shutil
import time
from typing import TYPE_CHECKING

from pickeval.errors import EXIT_OK
from pickeval.evaluate import EvaluationOptions
from pickeval.lake import Lake
from pickeval.models.checkpoint import file_sha256
from pickeval.reeval import EVALUATED, WAITING, read_registry, reevaluate
from pickeval.reeval.digests import DIGEST_CACHE

if TYPE_CHECKING:
    from pathlib import Path

    import pytest

QUICK = EvaluationOptions(n_replicates=50)


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file())


def test_a_pass_hashes_only_the_files_whose_fingerprint_changed(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tree = tmp_path / "checkpoints"
    good = shutil.copytree(shallow_checkpoint, tree / "good")
    an_hour_ago = time.time() - 3600
    for path in _files(good):  # dropped in a while ago, as a nightly pass finds them
        os.utime(path, (an_hour_ago, an_hour_ago))
    hashed: list[str] = []
    real = file_sha256

    def counting(path: Path) -> str:
        hashed.append(path.name)
        return real(path)

    monkeypatch.setattr("pickeval.reeval.digests.file_sha256", counting)
    first = reevaluate(lake_copy, tree, options=QUICK, settle_s=0)
    assert [o.status for o in first.new] == [EVALUATED]
    assert sorted(hashed) == sorted(p.name for p in _files(good))
    assert (lake_copy / DIGEST_CACHE).is_file()
    hashed.clear()
    second = reevaluate(lake_copy, tree, options=QUICK, settle_s=0)
    assert not second.new and hashed == []  # nothing new, and no byte read
    weights = good / "model.json"
    os.utime(weights, (an_hour_ago + 60, an_hour_ago + 60))  # touched, same content: hashed again alone
    third = reevaluate(lake_copy, tree, options=QUICK, settle_s=0)
    assert not third.new and hashed == ["model.json"]
    hashed.clear()
    (lake_copy / DIGEST_CACHE).write_text("{damaged")  # a cache only: rebuilt, never an error
    assert not reevaluate(lake_copy, tree, options=QUICK, settle_s=0).new
    assert sorted(hashed) == sorted(p.name for p in _files(good))


def test_a_checkpoint_still_being_copied_waits_and_is_evaluated_once_complete(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tree = tmp_path / "checkpoints"
    folder = shutil.copytree(shallow_checkpoint, tree / "arriving")
    weights = folder / "model.json"
    whole = weights.read_bytes()
    weights.write_bytes(whole[: len(whole) // 2])  # half copied when the pass starts
    real_sleep = time.sleep
    copies: list[int] = []

    def copy_goes_on(seconds: float) -> None:  # the copy completes during the pass's wait
        if not copies:
            copies.append(1)
            weights.write_bytes(whole)
        real_sleep(seconds)

    monkeypatch.setattr("pickeval.reeval.discover.time.sleep", copy_goes_on)
    lines: list[str] = []
    first = reevaluate(lake_copy, tree, options=QUICK, settle_s=0.01, log=lines.append)
    (outcome,) = first.outcomes
    assert outcome.status == WAITING and first.exit_code == EXIT_OK and copies == [1]
    assert lines == [outcome.line()] and "judged next pass" in lines[0]
    assert "still being written" in first.summary()
    assert not read_registry(Lake(lake_copy))  # no failed row
    second = reevaluate(lake_copy, tree, options=QUICK, settle_s=0.01)
    assert [o.status for o in second.new] == [EVALUATED] and second.exit_code == EXIT_OK
    assert [r.status for r in read_registry(Lake(lake_copy)).values()] == [EVALUATED]


def test_a_copy_judged_half_written_leaves_no_stale_failed_row_once_complete(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    folder = shutil.copytree(shallow_checkpoint, tree / "arriving")
    weights = folder / "model.json"
    whole = weights.read_bytes()
    weights.write_bytes(whole[: len(whole) // 2])  # a copy that paused for longer than the wait
    first = reevaluate(lake_copy, tree, options=QUICK, settle_s=0)
    assert [o.status for o in first.new] == ["failed"]
    weights.write_bytes(whole)
    second = reevaluate(lake_copy, tree, options=QUICK, settle_s=0)
    assert [o.status for o in second.new] == [EVALUATED]
    assert sorted(r.status for r in read_registry(Lake(lake_copy)).values()) == ["evaluated", "failed"]
    assert [s.status for s in second.standings] == [EVALUATED]  # the failure of content gone is history
    markdown = (tree / "leaderboard.md").read_text()
    assert "| evaluated |" in markdown and "| failed |" not in markdown
