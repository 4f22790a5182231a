"""Issue 20, N11: a model's NaN scores and an empty test role are said as what they are.

A deep checkpoint whose weights give NaN (saved through the model's own writer, so its hashes hold)
scored every pick it was given NaN; predict dropped them and reported "picks without inputs". It is
now refused as broken, naming the checkpoint and how many of its scores were NaN, and nothing is
stored. A split whose test role holds no picks was diagnosed the same way ("0 picks scored by every
model"); evaluate and reeval now name the split and the role.
"""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING

import pytest

from pickeval.errors import ConfigError, ModelError
from pickeval.evaluate import EvaluationOptions, evaluate_models
from pickeval.lake import Lake
from pickeval.models.predict import predict, read_predictions
from pickeval.reeval.scoring import ScoreTask, score_checkpoint
from pickeval.splits import SplitRule, make_split
from tests.models.deep.conftest import crops_lake, tiny_checkpoint  # noqa: F401  (fixtures)
from tests.support.model_lake import COPIED, copy_lake

if TYPE_CHECKING:
    from pathlib import Path


def test_nan_scores_of_a_deep_model_are_named_not_missing_inputs(
    crops_lake: Path,  # noqa: F811
    tiny_checkpoint: Path,  # noqa: F811
    tmp_path: Path,
) -> None:
    torch = pytest.importorskip("torch")
    from pickeval.models.deep.model import DeepModel

    model = DeepModel.load(tiny_checkpoint)
    with torch.no_grad():
        for parameter in model.net.parameters():
            parameter.fill_(math.nan)
    broken = tmp_path / "nan-weights"
    meta = model.save(broken)
    lake = copy_lake(crops_lake, tmp_path / "lake", tables=(*COPIED, "splits", "crops"))
    with pytest.raises(ModelError) as raised:
        predict(lake, broken, split="default", role="test")
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith(f"checkpoint {broken}: ")
    counted = re.search(r"(\d+) of (\d+) NaN or infinite scores; the checkpoint is broken", message)
    assert counted is not None and counted[1] == counted[2] and int(counted[1]) > 0
    assert "without inputs" not in message
    assert read_predictions(Lake(lake), meta.content_hash).num_rows == 0


def test_an_empty_test_role_is_named(lake_copy: Path, shallow_checkpoint: Path) -> None:
    make_split(Lake(lake_copy), name="future", rule=SplitRule(strategy="time", test_from="2099-01-01"))
    with pytest.raises(
        ConfigError, match=r"^split 'future': its test role holds no picks, so there is nothing"
    ):
        evaluate_models(lake_copy, ["oracle"], split="future", options=EvaluationOptions(n_replicates=20))
    (line,) = predict(lake_copy, "picker", split="future", role="test").lines()
    assert line == "picker (picker): nothing to score: split 'future', role test, holds no picks"
    task = ScoreTask(str(lake_copy), str(shallow_checkpoint), "c" * 64, "future", "test")
    result = score_checkpoint(task)
    assert result.lake_side  # the lake's split, not the checkpoint: never held against it
    assert result.error == "split 'future': its test role holds no picks; nothing to score"
