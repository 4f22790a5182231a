"""`train_deep`: the library entry of both stages, as ``pickeval train deep`` and the demo call it.

>>> train_deep(lake, split="default", out="ckpt/deep", config="cpu-small")        # pretrain, then finetune
>>> train_deep(lake, split="default", out="ckpt/pre", config="cpu-small", stage="pretrain")
>>> train_deep(lake, split="default", out="ckpt/deep", config="cpu-small", pretrained="ckpt/pre")
>>> train_deep(lake, split="default", out="ckpt/deep", config="cpu-small", init="multimae-b.safetensors")

``stage="auto"`` finetunes when the encoder's start is given (``pretrained``, ``init``, or
``finetune.init = "random"``) and otherwise pretrains first, into ``<out>.pretrain/`` beside ``out``.
A run killed half-way continues when started again with the same arguments (`ResumeState`).

A pretraining is reused (``<out>.pretrain/`` found, or ``pretrained`` given) only when its encoder saw
none of the scenes of the split's validation and test roles: one pretrained on another split whose
train role holds them would carry the held-out scenes into the model (`check_pretraining`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import pyarrow.compute as pc

from pickeval.errors import ConfigError, ModelError
from pickeval.lake import Lake
from pickeval.models.checkpoint import (
    check_new_checkpoint_folder,
    read_checkpoint,
    read_checkpoint_training_picks,
)
from pickeval.models.deep.config import DeepConfig, load_deep_config
from pickeval.models.deep.finetune import PRETRAIN_KIND, finetune
from pickeval.splits import read_split

if TYPE_CHECKING:
    from pickeval.engine import Progress
    from pickeval.models.checkpoint import CheckpointMeta
    from pickeval.models.deep.model import DeepModel

__all__ = ["Stage", "check_pretraining", "pretrain_deep", "train_deep", "train_fused"]

Stage = Literal["auto", "pretrain", "finetune"]


def _config(config: DeepConfig | Path | str | None) -> DeepConfig:
    return config if isinstance(config, DeepConfig) else load_deep_config(config or "cpu-small")


def _check_out(out: Path) -> None:
    check_new_checkpoint_folder(out)  # refused (not empty, not writable) before any training starts


def check_pretraining(lake: Lake, pretrained: Path, *, split: str, fix: str) -> None:
    """Refuse (`ModelError`, ending with ``fix``) a finetuning on ``split`` from the pretraining
    ``pretrained`` when its encoder saw scenes of the split's validation or test role; one that did not
    record its scenes passes only for the split it was pretrained on."""
    meta = read_checkpoint(pretrained)
    if meta.kind != PRETRAIN_KIND:
        return  # finetune names the wrong kind
    seen = read_checkpoint_training_picks(pretrained)
    if not seen.known:
        if meta.split == split:
            return  # one split's train role never holds its own held-out scenes
        msg = (
            f"{pretrained}: pretrained on split {meta.split!r} and records no scenes to check against "
            f"split {split!r}'s validation and test scenes; {fix}"
        )
        raise ModelError(msg)
    held_out = read_split(lake, split).filter(pc.field("role") != "train")
    roles = held_out.column("role").to_pylist()
    leaked = [r for p, r in zip(held_out.column("pick_id").to_pylist(), roles, strict=True) if p in seen.all]
    if leaked:
        counts = ", ".join(f"{leaked.count(r)} {r}" for r in ("validation", "test") if r in leaked)
        msg = (
            f"{pretrained}: pretrained on split {meta.split!r}, whose scenes hold {counts} picks of split "
            f"{split!r}: its encoder saw the scenes this model is to be judged on; {fix}"
        )
        raise ModelError(msg)


def pretrain_deep(
    lake: Lake | Path | str,
    *,
    split: str,
    out: Path | str,
    config: DeepConfig | Path | str | None = None,
    progress: Progress | None = None,
    stop_after_steps: int | None = None,
) -> CheckpointMeta:
    """In-domain MultiMAE pretraining on the scenes of the train role of ``split``; writes a
    ``deep-pretrain`` checkpoint (the encoder's weights) to ``out``."""
    from pickeval.models.deep.pretrain_stage import pretrain

    store = lake if isinstance(lake, Lake) else Lake(lake)
    folder = Path(out)
    _check_out(folder)
    return pretrain(
        store,
        split=split,
        config=_config(config),
        out=folder,
        progress=progress,
        stop_after_steps=stop_after_steps,
    )


def train_deep(
    lake: Lake | Path | str,
    *,
    split: str,
    out: Path | str,
    config: DeepConfig | Path | str | None = None,
    stage: Stage = "auto",
    init: Path | str | None = None,
    pretrained: Path | str | None = None,
    progress: Progress | None = None,
    stop_after_steps: int | None = None,
) -> DeepModel | CheckpointMeta:
    """Train the deep model on ``split`` of ``lake`` into the checkpoint folder ``out``: a finetuned
    `DeepModel` (stages ``auto`` and ``finetune``) or a pretraining's metadata (``pretrain``)."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    settings = _config(config)
    folder = Path(out)
    if stage == "pretrain":
        if init is not None or pretrained is not None:
            msg = "--stage pretrain starts from random weights: drop --init / --pretrained"
            raise ConfigError(msg)
        return pretrain_deep(
            store,
            split=split,
            out=folder,
            config=settings,
            progress=progress,
            stop_after_steps=stop_after_steps,
        )
    _check_out(folder)
    start = Path(pretrained) if pretrained is not None else None
    if stage == "auto" and start is None and init is None and settings.finetune.init == "pretrained":
        start = folder.with_name(folder.name + ".pretrain")
        if (start / "pickeval-model.json").is_file():
            fix = f"remove {start} to pretrain again on split {split!r}, or train into another --out"
            check_pretraining(store, start, split=split, fix=fix)
        else:
            pretrain_deep(store, split=split, out=start, config=settings, progress=progress)
    elif start is not None:
        fix = (
            f"pass a pretraining of split {split!r} (`pickeval train deep --stage pretrain --split {split}`)"
        )
        check_pretraining(store, start, split=split, fix=fix)
    model, resume = finetune(
        store,
        split=split,
        config=settings,
        out=folder,
        pretrained=start,
        init=Path(init) if init is not None else None,
        progress=progress,
        stop_after_steps=stop_after_steps,
    )
    model.save(folder)
    resume.remove()
    return model


def train_fused(
    lake: Lake | Path | str,
    *,
    split: str,
    out: Path | str,
    config: DeepConfig | Path | str | None = None,
    stage: Stage = "auto",
    init: Path | str | None = None,
    pretrained: Path | str | None = None,
    progress: Progress | None = None,
    stop_after_steps: int | None = None,
) -> DeepModel | CheckpointMeta:
    """Train the fused model (``kind = "fused"``: the deep network with the shallow model's expert
    features in its head) as `train_deep` does; any deep config (default ``fused-cpu-small``) is made
    fused, with its ``[fused]`` settings."""
    settings = load_deep_config(config or "fused-cpu-small") if not isinstance(config, DeepConfig) else config
    return train_deep(
        lake,
        split=split,
        out=out,
        config=dataclasses.replace(settings, kind="fused"),
        stage=stage,
        init=init,
        pretrained=pretrained,
        progress=progress,
        stop_after_steps=stop_after_steps,
    )
