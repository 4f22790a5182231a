"""`train_deep`: the library entry of both stages, as ``pickeval train deep`` and the demo call it.

>>> train_deep(lake, split="default", out="ckpt/deep", config="cpu-small")        # pretrain, then finetune
>>> train_deep(lake, split="default", out="ckpt/pre", config="cpu-small", stage="pretrain")
>>> train_deep(lake, split="default", out="ckpt/deep", config="cpu-small", pretrained="ckpt/pre")
>>> train_deep(lake, split="default", out="ckpt/deep", config="cpu-small", init="multimae-b.safetensors")

``stage="auto"`` finetunes when the encoder's start is given (``pretrained``, ``init``, or
``finetune.init = "random"``) and otherwise pretrains first, into ``<out>.pretrain/`` beside ``out``.
A run killed half-way continues when started again with the same arguments (`ResumeState`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Literal

from pickeval.errors import ConfigError
from pickeval.lake import Lake
from pickeval.models.checkpoint import check_new_checkpoint_folder
from pickeval.models.deep.config import DeepConfig, load_deep_config
from pickeval.models.deep.finetune import finetune

if TYPE_CHECKING:
    from pickeval.engine import Progress
    from pickeval.models.checkpoint import CheckpointMeta
    from pickeval.models.deep.model import DeepModel

__all__ = ["Stage", "pretrain_deep", "train_deep"]

Stage = Literal["auto", "pretrain", "finetune"]


def _config(config: DeepConfig | Path | str | None) -> DeepConfig:
    return config if isinstance(config, DeepConfig) else load_deep_config(config or "cpu-small")


def _check_out(out: Path) -> None:
    check_new_checkpoint_folder(out)  # refused (not empty, not writable) before any training starts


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
        if not (start / "pickeval-model.json").is_file():
            pretrain_deep(store, split=split, out=start, config=settings, progress=progress)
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
