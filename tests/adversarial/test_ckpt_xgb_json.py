"""A malformed XGBoost ``model.json`` (hashes recomputed, so the tamper check passes) used to crash
predict, report and reeval with a segmentation fault inside XGBoost's loader: its tree structure is
now checked in Python first, and each case is one line naming the tree and node."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import pytest

from pickeval.errors import ModelError
from pickeval.lake import Lake
from pickeval.models import ShallowModel
from pickeval.models.predict import load_model
from tests.adversarial._ckpt import edit_model_json, placed, rehashed

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

Trees = list[dict[str, Any]]


def _split_tree(trees: Trees) -> dict[str, Any]:
    """The first tree with a split below the root (3 levels: room for a cycle that skips the root)."""
    return next(t for t in trees if len(t["left_children"]) >= 5 and t["left_children"][1] != -1)


def _cycle(trees: Trees) -> None:
    tree = _split_tree(trees)
    tree["left_children"][1] = 0  # node 1 points back at the root


def _cycle_below(trees: Trees) -> None:
    tree = _split_tree(trees)
    grandchild = tree["left_children"][1]
    tree["left_children"][grandchild], tree["right_children"][grandchild] = 1, 1  # 1 -> grandchild -> 1


def _out_of_range(trees: Trees) -> None:
    _split_tree(trees)["right_children"][0] = 10**6


def _bad_split_index(trees: Trees) -> None:
    _split_tree(trees)["split_indices"][0] = 10**6


def _short_array(trees: Trees) -> None:
    tree = _split_tree(trees)
    tree["split_conditions"] = tree["split_conditions"][:2]


def _categories_past_the_end(trees: Trees) -> None:
    tree = _split_tree(trees)
    tree["split_type"][0] = 1
    tree["categories_nodes"], tree["categories_segments"], tree["categories_sizes"] = [0], [10**6], [4]


CASES: dict[str, tuple[Callable[[Trees], None], str]] = {
    "cyclic children": (_cycle, "child 0"),
    "a cycle below the root": (_cycle_below, "reached twice"),
    "an out-of-range child": (_out_of_range, "child 1000000"),
    "a bad split index": (_bad_split_index, "feature 1000000"),
    "an array of the wrong length": (_short_array, "split_conditions"),
    "categories past the end": (_categories_past_the_end, "categories"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_malformed_tree_is_refused_in_one_line_before_xgboost_reads_it(
    case: str, shallow_checkpoint: Path, sim_lake: Path, tmp_path: Path
) -> None:
    change, named = CASES[case]
    folder = edit_model_json(placed(shallow_checkpoint, tmp_path / "bad"), change)
    for load in (ShallowModel.load, load_model):
        with pytest.raises(ModelError, match="not a model XGBoost can safely load") as err:
            load(folder)
        message = str(err.value)
        assert named in message and "tree " in message and "\n" not in message
        assert "retrain" in message
    # The healthy original still loads and scores: the checks refuse nothing XGBoost writes.
    ids = Lake(sim_lake).table("picks", columns=["pick_id"]).column(0).to_pylist()
    scored, _ = ShallowModel.load(shallow_checkpoint).predict(Lake(sim_lake), ids)
    assert len(scored) == len(ids)


def test_a_model_of_another_feature_count_is_refused(shallow_checkpoint: Path, tmp_path: Path) -> None:
    folder = placed(shallow_checkpoint, tmp_path / "bad")
    path = folder / "model.json"
    model = json.loads(path.read_text())
    learner = model["learner"]
    learner["learner_model_param"]["num_feature"] = "1"
    learner["feature_names"], learner["feature_types"] = (
        learner["feature_names"][:1],
        learner["feature_types"][:1],
    )
    rehashed(folder, edit=lambda _: path.write_text(json.dumps(model)))
    with pytest.raises(ModelError, match="num_feature is 1, its config lists"):
        ShallowModel.load(folder)
