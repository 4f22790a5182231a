"""Checkpoints: save -> load gives identical predictions; tampering is refused; nothing is unpickled."""

from __future__ import annotations

import json
import pickle
import shutil
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.errors import ModelError
from pickeval.features.registry import FEATURE_SET_VERSION
from pickeval.lake import Lake
from pickeval.models import ShallowModel, read_checkpoint
from pickeval.models.checkpoint import METADATA_FILE, CheckpointMeta, write_checkpoint
from pickeval.models.shallow import ShallowConfig
from pickeval.models.training_picks import TRAINING_PICKS_FILE

if TYPE_CHECKING:
    from pathlib import Path


def _ids(lake: Path) -> list[str]:
    ids: list[str] = Lake(lake).table("picks", columns=["pick_id"]).column(0).to_pylist()
    return ids


def test_save_load_gives_identical_predictions(
    sim_lake: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    first = ShallowModel.load(shallow_checkpoint)
    ids, scores = first.predict(Lake(sim_lake), _ids(sim_lake))
    again = tmp_path / "copy"
    shutil.copytree(shallow_checkpoint, again)  # a moved checkpoint is the same model
    ids2, scores2 = ShallowModel.load(again).predict(Lake(sim_lake), _ids(sim_lake))
    assert ids == ids2 and len(ids) == len(_ids(sim_lake))
    np.testing.assert_array_equal(scores, scores2)
    assert ((scores > 0) & (scores < 1)).all()
    assert ShallowModel.load(again).info.model_id == first.info.model_id


def test_metadata_records_what_the_issue_asks(shallow_checkpoint: Path, sim_lake: Path) -> None:
    data = json.loads((shallow_checkpoint / METADATA_FILE).read_text())
    assert data["format_version"] == 1 and data["kind"] == "shallow" and data["split"] == "default"
    assert data["feature_set_version"] == FEATURE_SET_VERSION and data["crop_set_version"] is None
    assert sorted(data["training_data"]["sources"]) == sorted(Lake(sim_lake).manifest.committed_ids())
    assert {"auc", "log_loss", "brier", "n"} <= set(data["validation"])
    assert data["pickeval_version"] and len(data["content_hash"]) == 64
    assert sorted(p.name for p in shallow_checkpoint.iterdir()) == [
        "model.json",
        METADATA_FILE,
        TRAINING_PICKS_FILE,
    ]
    assert set(data["files"]) == {"model.json", TRAINING_PICKS_FILE}
    # The config round-trips through the one config loader.
    meta = read_checkpoint(shallow_checkpoint)
    model = ShallowModel.load(shallow_checkpoint)
    assert isinstance(model.config, ShallowConfig) and meta.config_toml.count("n_estimators") == 1


def _tampered(src: Path, tmp_path: Path) -> Path:
    out = tmp_path / "tampered"
    shutil.copytree(src, out)
    return out


def test_changed_weights_are_refused(shallow_checkpoint: Path, tmp_path: Path) -> None:
    out = _tampered(shallow_checkpoint, tmp_path)
    weights = json.loads((out / "model.json").read_text())
    trees = weights["learner"]["gradient_booster"]["model"]["trees"]
    trees[0]["base_weights"][0] += 1.0
    (out / "model.json").write_text(json.dumps(weights))
    with pytest.raises(ModelError, match="weights were changed"):
        ShallowModel.load(out)


def test_changed_feature_version_is_refused(shallow_checkpoint: Path, tmp_path: Path) -> None:
    out = _tampered(shallow_checkpoint, tmp_path)
    data = json.loads((out / METADATA_FILE).read_text())
    data["feature_set_version"] = FEATURE_SET_VERSION + 1
    (out / METADATA_FILE).write_text(json.dumps(data))
    with pytest.raises(ModelError, match="content hash mismatch"):
        ShallowModel.load(out)


def test_a_rehashed_checkpoint_of_another_feature_set_is_refused_with_the_fix(
    shallow_checkpoint: Path, tmp_path: Path
) -> None:
    out = _tampered(shallow_checkpoint, tmp_path)
    meta = read_checkpoint(out)
    other = CheckpointMeta(**{**meta.__dict__, "feature_set_version": FEATURE_SET_VERSION + 1})
    body = other.body()
    (out / METADATA_FILE).write_text(json.dumps({**body, "content_hash": other.computed_hash()}))
    with pytest.raises(
        ModelError, match=rf"feature set v{FEATURE_SET_VERSION + 1}.*retrain it \(`pickeval train shallow"
    ):
        ShallowModel.load(out)


def test_another_format_version_gets_a_migration_message(shallow_checkpoint: Path, tmp_path: Path) -> None:
    out = _tampered(shallow_checkpoint, tmp_path)
    data = json.loads((out / METADATA_FILE).read_text())
    data["format_version"] = 99
    (out / METADATA_FILE).write_text(json.dumps(data))
    with pytest.raises(ModelError, match=r"format_version 99.*retrain the model"):
        ShallowModel.load(out)


def test_nothing_is_unpickled(
    sim_lake: Path, shallow_checkpoint: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("pickle was used")

    for name in ("load", "loads", "Unpickler"):
        monkeypatch.setattr(pickle, name, refuse)
    model = ShallowModel.load(shallow_checkpoint)
    ids, _ = model.predict(Lake(sim_lake), _ids(sim_lake)[:20])
    assert ids


def test_a_folder_without_metadata_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"no pickeval-model\.json"):
        ShallowModel.load(tmp_path)


def test_facts_of_the_training_run_are_stored_but_do_not_change_the_model_id(tmp_path: Path) -> None:
    def written(folder: Path, seconds: float) -> CheckpointMeta:
        folder.mkdir()
        (folder / "weights.bin").write_bytes(b"the same weights")
        meta = CheckpointMeta(
            kind="shallow",
            name="m",
            config_toml="",
            feature_set_version=FEATURE_SET_VERSION,
            crop_set_version=None,
            split="s",
            training_sources=("a",),
            validation={"auc": 0.5},
            run={"train_seconds": seconds, "device": "cpu"},
        )
        return write_checkpoint(folder, meta, ["weights.bin"])

    first, second = written(tmp_path / "one", 12.5), written(tmp_path / "two", 99.0)
    assert first.content_hash == second.content_hash
    assert read_checkpoint(tmp_path / "two").run == {"train_seconds": 99.0, "device": "cpu"}
    assert "run" in json.loads((tmp_path / "one" / METADATA_FILE).read_text())
    changed = CheckpointMeta(**{**first.__dict__, "extra": {"changed": True}})
    assert changed.computed_hash() != first.content_hash  # what defines the model does change the id
