"""The overlap rule names each model once, however often a run names it."""

from __future__ import annotations

import pytest

from pickeval.evaluate.overlap import TrainTestOverlapError, check_overlap
from pickeval.models.contract import ModelInfo
from pickeval.models.training_picks import TrainingPicks

MODEL = ModelInfo(model_id="a" * 64, name="shallow", kind="shallow", score_kind="probability")
OTHER = ModelInfo(model_id="b" * 64, name="other", kind="shallow", score_kind="probability")
LEARNED = TrainingPicks(train=frozenset({"p1", "p2"}), validation=frozenset({"p3"}))


def test_a_target_that_is_also_the_reward_model_is_refused_in_one_sentence() -> None:
    # policy-eval passes a model given as --models and --reward-model twice
    with pytest.raises(TrainTestOverlapError) as refused:
        check_overlap(
            [(MODEL, LEARNED), (MODEL, LEARNED)], ["p1", "p3", "p9"], role="test", allow_overlap=False
        )
    assert str(refused.value).count("saw 2 of the 3 test picks") == 1
    assert [o.model_id for o in refused.value.overlaps] == [MODEL.model_id]


def test_each_distinct_model_keeps_its_place_once() -> None:
    found = check_overlap(
        [(OTHER, TrainingPicks()), (MODEL, LEARNED), (OTHER, TrainingPicks())],
        ["p1"],
        role="test",
        allow_overlap=True,
    )
    assert [(o.name, o.n_seen) for o in found] == [("other", 0), ("shallow", 1)]
