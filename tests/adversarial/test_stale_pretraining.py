"""Issue 20, N13: a pretraining of another split is not reused for this one.

``train deep --out X`` reuses ``X.pretrain/`` when it is there, and an ablation plan reuses its
``pretrain-*`` folder. A pretraining made on another split (here: the same lake split with another
salt, whose train role holds scenes of the ``default`` split's test role) carried those scenes into the
encoder of a model to be judged on them. The pretraining now records the picks of every scene it saw
(and its split's test-scene fingerprint); reusing one that saw held-out scenes of the split is refused
with one line naming the folder and the fix, and an ablation on another split pretrains its own.
"""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pytest

pytest.importorskip("torch")

from pickeval.errors import ModelError
from pickeval.evaluate.ablate import AblationPlan, Variant, _pretrain_key, run_plan
from pickeval.lake import Lake
from pickeval.models.checkpoint import read_checkpoint, read_checkpoint_training_picks
from pickeval.models.deep.train import check_pretraining, pretrain_deep, train_deep
from pickeval.splits import SplitRule, make_split, read_split
from tests.models.deep.conftest import crops_lake, tiny_config  # noqa: F401  (a fixture)
from tests.support.model_lake import COPIED, copy_lake

if TYPE_CHECKING:
    from pathlib import Path

PRETRAINED = {"finetune.init": "pretrained"}


def _lake(base: Path, out: Path) -> Path:
    lake = copy_lake(base, out, tables=(*COPIED, "splits", "scene_images", "crops"))
    make_split(Lake(lake), name="other", rule=SplitRule(salt="another draw"))
    return lake


def _test_picks_in_other_train(lake: Path) -> int:
    test = set(read_split(lake, "default", role="test").column("pick_id").to_pylist())
    train = set(read_split(lake, "other", role="train").column("pick_id").to_pylist())
    return len(test & train)


def test_train_deep_refuses_a_pretraining_of_another_split(
    crops_lake: Path,  # noqa: F811
    tmp_path: Path,
) -> None:
    lake = _lake(crops_lake, tmp_path / "lake")
    assert _test_picks_in_other_train(lake) > 0
    config = tiny_config(**PRETRAINED)
    out = tmp_path / "ckpt" / "deep"
    stale = out.with_name("deep.pretrain")
    meta = pretrain_deep(lake, split="other", out=stale, config=config)
    assert meta.split == "other" and len(str(meta.extra["split_test_scenes"])) == 16
    assert read_checkpoint_training_picks(stale).train  # the picks of every scene it saw

    with pytest.raises(ModelError) as raised:
        train_deep(lake, split="default", out=out, config=config)
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith(f"{stale}: pretrained on split 'other', whose scenes hold ")
    assert "test picks of split 'default'" in message and f"remove {stale}" in message
    assert not out.exists() or not any(out.iterdir())  # nothing trained

    with pytest.raises(ModelError, match=r"pass a pretraining of split 'default'"):
        train_deep(lake, split="default", out=tmp_path / "given", config=config, pretrained=stale)

    # A pretraining of the split itself is reused as before.
    own = pretrain_deep(lake, split="default", out=tmp_path / "own.pretrain", config=config)
    check_pretraining(Lake(lake), tmp_path / "own.pretrain", split="default", fix="")
    assert own.split == "default"


def test_an_ablation_refuses_a_pretraining_that_saw_its_test_scenes(
    crops_lake: Path,  # noqa: F811
    tmp_path: Path,
) -> None:
    lake = _lake(crops_lake, tmp_path / "lake")
    config = tiny_config(**PRETRAINED)
    plan = AblationPlan(
        name="stale-pretrain",
        split="default",
        default="default",
        variants=(Variant(name="default", axis="reference", config=config),),
    )
    out = tmp_path / "ablation"
    folder = out / f"pretrain-{_pretrain_key(config, 'default')}"
    pretrain_deep(lake, split="other", out=tmp_path / "other.pretrain", config=config)
    shutil.copytree(tmp_path / "other.pretrain", folder)  # as a plan run on a same-named split left it
    with pytest.raises(ModelError) as raised:
        run_plan(lake, plan, out=out, n_replicates=20)
    assert str(raised.value).startswith(f"{folder}: pretrained on split 'other'")
    assert f"remove {folder} to pretrain again on split 'default'" in str(raised.value)
    assert not (out / "variants").exists()
    # Another split of the plan has a pretraining folder of its own.
    assert _pretrain_key(config, "other") != _pretrain_key(config, "default")
    assert read_checkpoint(folder).split == "other"
