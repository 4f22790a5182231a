"""``pickeval-model.json`` that a person or a pipeline got wrong, or built to hurt: each is one line
naming the file and the field, never a traceback (``RecursionError`` for 100k nested ``[``,
``ValueError: Out of range float`` for NaN in ``validation``, ``TypeError`` for sources that are not
strings), and in a reeval pass it fails its own checkpoint while the others are evaluated."""

from __future__ import annotations

import json
import os
import threading
from typing import TYPE_CHECKING, Any

import pytest

from pickeval.errors import EXIT_FAILED, EXIT_OK, ModelError
from pickeval.evaluate import EvaluationOptions
from pickeval.models import read_checkpoint
from pickeval.models.checkpoint import MAX_METADATA_BYTES, METADATA_FILE
from pickeval.models.predict import load_model
from pickeval.reeval import EVALUATED, FAILED, reevaluate
from pickeval.reeval.discover import describe
from tests.adversarial._ckpt import placed

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

QUICK = EvaluationOptions(n_replicates=50)


def _nested(data: dict[str, Any]) -> str:
    del data
    return "[" * 100_000 + "]" * 100_000


def _edited(change: Callable[[dict[str, Any]], None]) -> Callable[[dict[str, Any]], str]:
    def write(data: dict[str, Any]) -> str:
        change(data)
        return json.dumps(data)  # NaN written as JSON's non-standard NaN, as Python does

    return write


CASES: dict[str, tuple[Callable[[dict[str, Any]], str], str]] = {
    "100k nested [": (_nested, "nested too deep"),
    "nested in a field": (
        _edited(lambda d: d["extra"].update(deep=json.loads("[" * 500 + "]" * 500))),
        "hash",
    ),
    "NaN in validation": (_edited(lambda d: d["validation"].update(auc=float("nan"))), "NaN"),
    "infinity in extra": (_edited(lambda d: d["extra"].update(best=float("inf"))), "Infinity"),
    "a string metric": (_edited(lambda d: d["validation"].update(auc="0.9")), "'validation'"),
    "sources not strings": (_edited(lambda d: d["training_data"].update(sources=[1, 2])), "'sources'"),
    "a version that is text": (_edited(lambda d: d.update(feature_set_version="1")), "feature_set_version"),
    "files not hashes": (_edited(lambda d: d["files"].update({"model.json": 7})), "'files'"),
    "a list, not an object": (lambda d: "[1, 2]", "not a JSON object"),
}


def _hostile(shallow_checkpoint: Path, at: Path, case: str) -> Path:
    folder = placed(shallow_checkpoint, at)
    path = folder / METADATA_FILE
    path.write_text(CASES[case][0](json.loads(path.read_text())))
    return folder


@pytest.mark.parametrize("case", list(CASES))
def test_hostile_metadata_is_one_line_naming_the_file(
    case: str, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    folder = _hostile(shallow_checkpoint, tmp_path / "bad", case)
    for read in (read_checkpoint, load_model):
        with pytest.raises(ModelError) as err:
            read(folder)
        message = str(err.value)
        assert str(folder / METADATA_FILE) in message and CASES[case][1] in message and "\n" not in message


def test_one_pass_fails_each_hostile_checkpoint_alone_and_the_next_pass_is_quiet(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    for number, case in enumerate(("100k nested [", "NaN in validation", "sources not strings")):
        _hostile(shallow_checkpoint, tree / f"bad-{number}", case)
    placed(shallow_checkpoint, tree / "good")
    first = reevaluate(lake_copy, tree, options=QUICK)
    by_name = {o.where[0].rsplit("/", 1)[-1]: o for o in first.outcomes}
    assert by_name["good"].status == EVALUATED
    for number in range(3):
        bad = by_name[f"bad-{number}"]
        assert bad.status == FAILED and METADATA_FILE in bad.record.error and "\n" not in bad.record.error
    assert first.exit_code == EXIT_FAILED
    again = reevaluate(lake_copy, tree, options=QUICK)
    assert not again.new and again.exit_code == EXIT_OK


def test_metadata_that_never_ends_is_not_read_while_checkpoints_are_found(tmp_path: Path) -> None:
    folder = tmp_path / "checkpoints" / "fifo"
    folder.mkdir(parents=True)
    os.mkfifo(folder / METADATA_FILE)  # as /dev/zero would, reading it never ends
    found: list[tuple[str, str]] = []
    reader = threading.Thread(target=lambda: found.append(describe(folder)), daemon=True)
    reader.start()
    reader.join(20)
    if reader.is_alive():  # unblock the reader before failing: a writer that closes at once
        os.close(os.open(folder / METADATA_FILE, os.O_WRONLY | os.O_NONBLOCK))
        reader.join(5)
        pytest.fail("describe() opened the FIFO and waited for a writer")
    assert found == [("", "")]
    with pytest.raises(ModelError, match=r"no pickeval-model\.json"):
        read_checkpoint(folder)


def test_metadata_past_the_size_bound_is_refused(shallow_checkpoint: Path, tmp_path: Path) -> None:
    folder = placed(shallow_checkpoint, tmp_path / "huge")
    path = folder / METADATA_FILE
    path.write_text(path.read_text() + " " * (MAX_METADATA_BYTES + 1))  # valid JSON, padded
    with pytest.raises(ModelError, match="larger than 64 MiB"):
        read_checkpoint(folder)
    assert describe(folder) == ("", "")
