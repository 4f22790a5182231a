"""Finetuning (``--stage finetune``): the pick-success network on the train role of a split.

The encoder starts from the in-domain pretraining (``--pretrained``, a ``--stage pretrain``
checkpoint), from MultiMAE weights (``--init``, e.g. the official ones, through `load_multimae`), or
at random (``finetune.init = "random"``: the paper's "no pretraining"); the pick-location adapter
always starts fresh, as no pretraining sees a pick. A finetuning modality the pretraining did not see
is refused. The encoder is finetuned at ``encoder_lr_scale`` of the head's rate, or frozen.

Loss: binary cross-entropy with the successes weighted by ``n_failures / n_successes``. After every
epoch the validation AUC is measured; training stops after ``patience`` epochs without a better one
and keeps the best epoch's weights. Resumable (`pickeval.models.deep.training.ResumeState`).
"""

from __future__ import annotations

import copy
import hashlib
import json
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow.compute as pc
import torch
import torch.nn.functional as F
from safetensors.torch import load_file

from pickeval.config import dumps_toml
from pickeval.errors import ConfigError, ModelError
from pickeval.features.crops import CROP_SET_VERSION
from pickeval.features.registry import FEATURE_SET_VERSION
from pickeval.metrics import brier_score_loss, log_loss, roc_auc_score
from pickeval.models.checkpoint import (
    CheckpointMeta,
    file_sha256,
    read_checkpoint,
    read_checkpoint_training_picks,
)
from pickeval.models.contract import labels_of
from pickeval.models.deep.config import PICK_MODALITIES
from pickeval.models.deep.data import CropSelection, PickStream, loader, usable_for
from pickeval.models.deep.inputs import model_feature_names, model_features, model_parts
from pickeval.models.deep.model import DeepModel, build_net
from pickeval.models.deep.net import PickSuccessNet, StackedViT, encoder_config
from pickeval.models.deep.training import (
    ResumeState,
    StepTimer,
    autocast,
    make_optimizer,
    maybe_compile,
    pick_device,
    progress_or_null,
    seed_everything,
    set_learning_rate,
    set_threads,
)
from pickeval.models.deep.weights import load_multimae
from pickeval.models.training_picks import TrainingPicks
from pickeval.splits import read_split

if TYPE_CHECKING:
    from pathlib import Path

    from numpy.typing import NDArray

    from pickeval.engine import Progress
    from pickeval.lake import Lake
    from pickeval.models.deep.config import DeepConfig
    from pickeval.models.deep.encoder import MultiViT

__all__ = ["ENCODER_FILE", "PRETRAIN_KIND", "TrainingStopped", "finetune"]

PRETRAIN_KIND = "deep-pretrain"
ENCODER_FILE = "encoder.safetensors"


class TrainingStopped(Exception):
    """Raised when a run stops on request (``stop_after_steps``) with its state saved for resuming."""


def initial_net(
    config: DeepConfig, *, pretrained: Path | None, init: Path | None
) -> tuple[PickSuccessNet, str]:
    """The network to finetune with its encoder initialised as the config says, and a label of where
    the encoder's weights came from."""
    settings = config.finetune
    net = build_net(config)
    if settings.init == "random":
        if pretrained is not None or init is not None:
            msg = (
                "finetune.init = 'random' trains from scratch: drop --pretrained / --init, or set "
                "finetune.init = 'pretrained'"
            )
            raise ConfigError(msg)
        return net, "random"
    if pretrained is not None and init is not None:
        msg = "give --pretrained (an in-domain pretraining) or --init (MultiMAE weights), not both"
        raise ConfigError(msg)
    if pretrained is None and init is None:
        msg = (
            "finetune.init = 'pretrained' needs --pretrained CKPT (a `pickeval train deep --stage pretrain` "
            "checkpoint) or --init WEIGHTS (MultiMAE weights); or set finetune.init = 'random'"
        )
        raise ConfigError(msg)
    wanted = settings.scene_modalities
    if pretrained is not None:
        meta = read_checkpoint(pretrained, weights=[ENCODER_FILE])
        if meta.kind != PRETRAIN_KIND:
            msg = f"--pretrained {pretrained}: a {meta.kind!r} checkpoint, not a {PRETRAIN_KIND!r} one"
            raise ModelError(msg)
        seen = tuple(meta.extra.get("modalities", ()))
        absent = [m for m in wanted if m not in seen]
        if absent:
            msg = (
                f"--pretrained {pretrained}: finetuning on {', '.join(absent)}, which the pretraining did "
                f"not see (it saw {', '.join(seen)}); pretrain with pretrain.modalities including "
                f"{', '.join(absent)}, or drop {', '.join(absent)} from finetune.modalities"
            )
            raise ModelError(msg)
        if meta.extra.get("encoder") != json.loads(json.dumps(config.encoder.__dict__)):
            msg = (
                f"--pretrained {pretrained}: its encoder ({meta.extra.get('encoder')}) differs from the "
                f"config's [encoder] ({config.encoder}); finetune with the config it was pretrained with"
            )
            raise ModelError(msg)
        state: dict[str, torch.Tensor] = load_file(str(pretrained / ENCODER_FILE))
        label = f"in-domain pretraining {meta.content_hash[:12]}"
    else:
        assert init is not None
        state, label = {}, f"--init {init.name} (sha256 {file_sha256(init)[:12]})"
    if isinstance(net.encoder, StackedViT):
        fresh = net.encoder.load_multivit(state if state else _read_init(init))
        absent = [m for m in fresh if m != "pick_location"]
        if absent:
            msg = f"{label}: no input adapter for {', '.join(absent)}; pretrain with it or drop it"
            raise ModelError(msg)
        return net, label
    fresh_ok = tuple(m for m in PICK_MODALITIES if m in settings.modalities)
    source: Any = state if state else init
    net.encoder = load_multimae(
        source,
        encoder_config(config, settings.modalities, settings.image_size),
        fresh_modalities=fresh_ok,
    )
    if "native" in settings.modalities:
        native_from_rgb(net.encoder, state if state else _read_init(init))
    if settings.encoder == "frozen":
        net.encoder.requires_grad_(False)
    return net, label


def native_from_rgb(encoder: MultiViT, state: dict[str, torch.Tensor]) -> bool:
    """Start the native view's patch projection from the pretrained RGB one: the same camera's RGB at
    its own scale, so the pretrained filters apply; the inside-mask channel starts at zero, so at first
    the padding reads as black. Returns whether RGB weights were there (else it stays fresh)."""
    weight, bias = state.get("input_adapters.rgb.proj.weight"), state.get("input_adapters.rgb.proj.bias")
    if weight is None or bias is None:
        return False
    own = encoder.adapter("native").state_dict()
    own["proj.weight"] = torch.cat([weight, torch.zeros_like(weight[:, :1])], dim=1)
    own["proj.bias"] = bias
    encoder.adapter("native").load_state_dict(own)
    encoder.load_notes = (*encoder.load_notes, "native: patch projection from the RGB adapter")
    return True


def _read_init(init: Path | None) -> dict[str, torch.Tensor]:
    from pickeval.models.deep.weights import read_state_dict

    assert init is not None
    return read_state_dict(init)[0]


def _role_ids(lake: Lake, split: str, role: str, usable: dict[str, str]) -> list[str]:
    members = read_split(lake, split).filter(pc.field("role") == role).column("pick_id").to_pylist()
    return sorted(p for p in members if p in usable)


def _check_labels(split: str, role: str, labels: NDArray[np.bool_], selection: CropSelection) -> None:
    if labels.size == 0 or labels.all() or not labels.any():
        msg = (
            f"split {split!r}: the {role} role holds {labels.size} picks with {selection.describe()} and "
            "needs successes and failures; compute crops (`pickeval features`) or choose a larger split"
        )
        raise ModelError(msg)


def evaluate_logits(
    net: PickSuccessNet, stream: PickStream, device: torch.device, *, bf16: bool, workers: int
) -> NDArray[np.float64]:
    out = np.full(len(stream.pick_ids), np.nan)
    net.eval()
    with torch.inference_mode():
        for batch in loader(stream, workers=workers):
            moved = batch.to(device)
            with autocast(device, bf16=bf16):
                logit = net(moved.images, moved.features)
            out[batch.index.numpy()] = logit.float().cpu().numpy()
    return out


def finetune(
    lake: Lake,
    *,
    split: str,
    config: DeepConfig,
    out: Path,
    pretrained: Path | None = None,
    init: Path | None = None,
    progress: Progress | None = None,
    stop_after_steps: int | None = None,
) -> tuple[DeepModel, ResumeState]:
    """Finetune on ``split`` of ``lake``: the model (not yet saved) and its resumable state (to remove
    once the checkpoint is written)."""
    started = time.monotonic()
    settings = config.finetune
    bar = progress_or_null(progress)
    seed_everything(config.seed)
    set_threads(config.threads)
    device = pick_device(config.device)
    selection = CropSelection.of(settings)
    usable = usable_for(lake, settings)
    data: dict[str, tuple[list[str], NDArray[np.bool_]]] = {}
    for role in ("train", "validation"):
        ids = _role_ids(lake, split, role, usable)
        labels = labels_of(lake, ids)[0]
        _check_labels(split, role, labels, selection)
        data[role] = (ids, labels)
    (train_ids, train_y), (val_ids, val_y) = data["train"], data["validation"]
    raw_train = model_features(lake, train_ids, config)
    mean, std = raw_train.statistics()
    parts = model_parts(config)
    train_x = raw_train.standardised(mean, std, parts=parts)
    val_x = model_features(lake, val_ids, config).standardised(mean, std, parts=parts)
    n_pos = int(train_y.sum())
    pos_weight = (train_y.size - n_pos) / n_pos if settings.class_balance == "pos_weight" else 1.0

    net, init_label = initial_net(config, pretrained=pretrained, init=init)
    net.to(device)
    encoder_scale = settings.encoder_lr_scale if init_label != "random" else 1.0
    head_parts = torch.nn.ModuleList([m for n, m in net.named_children() if n != "encoder"])
    optimizer = make_optimizer(
        [(net.encoder, encoder_scale), (head_parts, 1.0)],
        learning_rate=settings.learning_rate,
        weight_decay=settings.weight_decay,
    )
    train_stream = PickStream(
        lake.path,
        train_ids,
        usable,
        train_x,
        train_y.astype(np.float32),
        settings,
        train=True,
        seed=config.seed,
    )
    val_stream = PickStream(
        lake.path, val_ids, usable, val_x, val_y.astype(np.float32), settings, train=False, seed=config.seed
    )
    per_epoch = train_stream.batches_per_epoch()
    total = settings.epochs * per_epoch
    if settings.max_steps:
        total = min(total, settings.max_steps)
    warmup = max(1, total // 20)
    fingerprint = hashlib.sha256(
        json.dumps(
            [dumps_toml(config), split, sorted(lake.manifest.committed_ids()), init_label, len(train_ids)]
        ).encode()
    ).hexdigest()
    resume = ResumeState(out, fingerprint, every_s=config.checkpoint_every_s)
    counters: dict[str, Any] = {
        "epoch": 0,
        "batch": 0,
        "step": 0,
        "best_auc": -1.0,
        "best_epoch": -1,
        "bad": 0,
        "history": [],
    }
    best_state: dict[str, torch.Tensor] | None = None
    if resume.exists():
        counters, extra = resume.load({"net": net}, optimizer)
        best_state = extra.get("best")
    compiled = maybe_compile(net, device, enabled=config.compile)
    pos = torch.tensor(pos_weight, device=device)
    timer = StepTimer(total_steps=total - counters["step"])
    bar.start(total, f"finetune {config.name}")
    if counters["step"]:
        bar.advance(counters["step"], "resumed")

    def save_state() -> None:
        modules: dict[str, Any] = {"net": net}
        if best_state is not None:
            modules["best"] = best_state
        resume.save(modules, optimizer, counters)

    stopped = False
    try:
        while counters["epoch"] < settings.epochs and counters["step"] < total and not stopped:
            epoch = counters["epoch"]
            train_stream.epoch = epoch
            net.train()
            for index, batch in enumerate(loader(train_stream, workers=config.workers)):
                if index < counters["batch"]:
                    continue  # replayed after a resume: already trained on
                if counters["step"] >= total:
                    break
                set_learning_rate(optimizer, counters["step"], total=total, warmup=warmup)
                moved = batch.to(device)
                with autocast(device, bf16=config.bf16):
                    logit = compiled(moved.images, moved.features)
                loss = F.binary_cross_entropy_with_logits(logit.float(), moved.labels, pos_weight=pos)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()  # type: ignore[no-untyped-call]
                torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
                optimizer.step()
                counters["step"] += 1
                counters["batch"] = index + 1
                bar.advance(1, timer.update(float(loss.item()), int(batch.labels.shape[0])))
                if stop_after_steps is not None and counters["step"] >= stop_after_steps:
                    save_state()
                    raise TrainingStopped(f"stopped after {counters['step']} steps; state in {resume.folder}")
                if resume.due():
                    save_state()
            val_logits = evaluate_logits(net, val_stream, device, bf16=config.bf16, workers=config.workers)
            auc = roc_auc_score(val_y, val_logits)
            counters["history"].append({"epoch": epoch, "validation_auc": auc, "step": counters["step"]})
            if auc > counters["best_auc"]:
                counters.update(best_auc=auc, best_epoch=epoch, bad=0)
                best_state = copy.deepcopy({k: v.detach().cpu() for k, v in net.state_dict().items()})
            else:
                counters["bad"] += 1
            counters["epoch"], counters["batch"] = epoch + 1, 0
            stopped = counters["bad"] >= settings.patience
            save_state()
    except KeyboardInterrupt:
        save_state()
        raise
    bar.finish(f"best validation AUC {counters['best_auc']:.3f} (epoch {counters['best_epoch'] + 1})")
    assert best_state is not None
    net.load_state_dict(best_state)
    meta = CheckpointMeta(
        kind=config.kind,
        name=config.name,
        config_toml=dumps_toml(config),
        feature_set_version=FEATURE_SET_VERSION,
        crop_set_version=CROP_SET_VERSION,
        split=split,
        training_sources=tuple(sorted(lake.manifest.committed_ids())),
        validation={},
        extra={
            "stage": "finetune",
            "modalities": list(settings.modalities),
            "crops": {
                "variant": selection.variant,
                "crop_size": selection.crop_size,
                "padding_px": selection.padding_px,
                "pick_image_cups": selection.pick_image_cups,
                "image_size": settings.image_size,
            },
            "init": init_label,
            "pos_weight": pos_weight,
            "feature_names": list(model_feature_names(config)),
            "feature_mean": mean.tolist(),
            "feature_std": std.tolist(),
            "n_train": len(train_ids),
            "n_validation": len(val_ids),
            "best_epoch": counters["best_epoch"],
            "steps": counters["step"],
            "history": counters["history"],
        },
        run={
            "device": device.type,
            "train_samples_per_s": round(timer.samples_per_s, 2),
            "train_seconds": round(time.monotonic() - started, 1),  # of the run that finished it
        },
    )
    learned = TrainingPicks.of(train_ids, val_ids)
    if pretrained is not None:  # the encoder learned from its pretraining's scenes: evaluate's overlap rule
        seen = read_checkpoint_training_picks(pretrained)
        learned = TrainingPicks.of([*train_ids, *seen.train], val_ids) if seen.known else learned
    model = DeepModel(net, meta, config, learned)
    val_p = model.probabilities(
        evaluate_logits(net, val_stream, device, bf16=config.bf16, workers=config.workers)
    )
    metrics = {
        "auc": roc_auc_score(val_y, val_p),
        "log_loss": log_loss(val_y, val_p),
        "brier": brier_score_loss(val_y, val_p),
        "n": float(val_y.size),
    }
    model.meta = CheckpointMeta(**{**meta.__dict__, "validation": metrics})
    return model, resume
