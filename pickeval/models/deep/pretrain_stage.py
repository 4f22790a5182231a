"""In-domain pretraining (``--stage pretrain``): MultiMAE on the scenes of a split's train role.

`MultiMAEPretrain` (the encoder, Dirichlet masking, one spatial decoder per modality) learns to
reconstruct the hidden patches of random resized crops of the scenes
(`pickeval.models.deep.scenes.ScenePretrainData`), for ``pretrain.steps`` steps of AdamW with a
warm-up and a cosine decay. Only the train role's scenes are seen, so no test scene leaks into the
encoder. The masks come from one seeded ``torch.Generator`` whose state is saved with the run, so a
resumed pretraining draws the same masks as one never interrupted.

The checkpoint (kind ``deep-pretrain``) holds ``encoder.safetensors`` (the encoder in the official
MultiViT layout, no decoders: what `load_multimae` and ``--pretrained`` read) and its metadata: the
modalities, the encoder's shape, the steps and the last losses, the split (its name and a fingerprint
of its test scenes) and, as its training picks, every pick of the scenes it saw: a finetuning on
another split is refused when the encoder saw that split's held-out scenes
(`pickeval.models.deep.train.check_pretraining`).
"""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.compute as pc
import torch
from torch.utils.data import DataLoader

from pickeval.config import dumps_toml
from pickeval.errors import ModelError
from pickeval.models.checkpoint import CheckpointMeta, write_checkpoint
from pickeval.models.deep.finetune import ENCODER_FILE, PRETRAIN_KIND, TrainingStopped
from pickeval.models.deep.net import encoder_config
from pickeval.models.deep.pretrain import MultiMAEPretrain, PretrainConfig, save_encoder
from pickeval.models.deep.scenes import SceneCropConfig, ScenePretrainData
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
from pickeval.models.training_picks import TrainingPicks
from pickeval.splits import read_split

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from pickeval.engine import Progress
    from pickeval.lake import Lake
    from pickeval.models.deep.config import DeepConfig

__all__ = ["pretrain"]


def role_scenes(lake: Lake, split: str, role: str = "train") -> list[str]:
    """The scenes of the picks of the ``role`` of ``split``."""
    members = read_split(lake, split).filter(pc.field("role") == role).column("pick_id")
    picks = lake.table("picks", columns=["pick_id", "scene_id"])
    picks = picks.filter(pc.is_in(picks["pick_id"], pa.array(members.to_pylist(), pa.string())))
    return sorted(set(picks.column("scene_id").to_pylist()))


def train_scenes(lake: Lake, split: str) -> list[str]:
    """The scenes of the picks of the train role of ``split``."""
    return role_scenes(lake, split, "train")


def scene_picks(lake: Lake, scenes: Sequence[str]) -> list[str]:
    """Every pick of ``scenes``: what a pretraining on them has seen."""
    picks = lake.table("picks", columns=["pick_id", "scene_id"])
    picks = picks.filter(pc.is_in(picks["scene_id"], pa.array(list(scenes), pa.string())))
    return sorted(picks.column("pick_id").to_pylist())


def scenes_fingerprint(scenes: Sequence[str]) -> str:
    """16 hex digits naming a set of scenes."""
    return hashlib.sha256("\n".join(sorted(scenes)).encode()).hexdigest()[:16]


def pretrain(
    lake: Lake,
    *,
    split: str,
    config: DeepConfig,
    out: Path,
    progress: Progress | None = None,
    stop_after_steps: int | None = None,
) -> CheckpointMeta:
    settings = config.pretrain
    bar = progress_or_null(progress)
    seed_everything(config.seed)
    set_threads(config.threads)
    device = pick_device(config.device)
    scenes = train_scenes(lake, split)
    if not scenes:
        msg = f"split {split!r}: its train role has no scenes; run `pickeval split` on a lake with picks"
        raise ModelError(msg)
    enc = encoder_config(config, settings.modalities, settings.image_size)
    model = MultiMAEPretrain(
        enc,
        PretrainConfig(
            decoder_dim=settings.decoder_dim,
            decoder_depth=settings.decoder_depth,
            decoder_heads=settings.decoder_heads,
            visible_share=settings.visible_share,
            alpha=settings.dirichlet_alpha,
        ),
    ).to(device)
    optimizer = make_optimizer(
        [(model, 1.0)], learning_rate=settings.learning_rate, weight_decay=settings.weight_decay
    )
    data = ScenePretrainData(
        lake,
        config=SceneCropConfig(image_size=settings.image_size, semseg_stride=enc.semseg_stride),
        scene_ids=scenes,
        seed=config.seed,
        epochs=None,
    )
    batches = DataLoader(
        data,
        batch_size=settings.batch_size,
        num_workers=config.workers,
        multiprocessing_context="forkserver" if config.workers else None,
    )
    generator = torch.Generator(device="cpu").manual_seed(config.seed)
    fingerprint = hashlib.sha256(
        json.dumps(["pretrain", dumps_toml(config), split, sorted(lake.manifest.committed_ids())]).encode()
    ).hexdigest()
    resume = ResumeState(out, fingerprint, every_s=config.checkpoint_every_s)
    counters: dict[str, Any] = {"step": 0, "losses": {}}
    if resume.exists():
        counters, extra = resume.load({"model": model}, optimizer)
        generator.set_state(extra["generator"]["state"])
    total = settings.steps
    compiled = maybe_compile(model, device, enabled=config.compile)
    timer = StepTimer(total_steps=total - counters["step"])
    bar.start(total, f"pretrain {config.name} on {len(scenes)} scenes")
    if counters["step"]:
        bar.advance(counters["step"], "resumed")

    def save_state() -> None:
        resume.save({"model": model, "generator": {"state": generator.get_state()}}, optimizer, counters)

    model.train()
    try:
        for index, batch in enumerate(batches):
            if counters["step"] >= total:
                break
            if index < counters["step"]:
                continue  # replayed after a resume: the data stream continues where it stopped
            set_learning_rate(optimizer, counters["step"], total=total, warmup=settings.warmup_steps)
            moved = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
            with autocast(device, bf16=config.bf16):
                loss, parts = compiled(moved, generator=generator)
            optimizer.zero_grad(set_to_none=True)
            loss.float().backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            optimizer.step()
            counters["step"] += 1
            counters["losses"] = {
                "loss": float(loss.item()),
                **{m: float(v.item()) for m, v in parts.items()},
            }
            bar.advance(1, timer.update(float(loss.item()), int(next(iter(batch.values())).shape[0])))
            if stop_after_steps is not None and counters["step"] >= stop_after_steps:
                save_state()
                raise TrainingStopped(f"stopped after {counters['step']} steps; state in {resume.folder}")
            if resume.due():
                save_state()
    except KeyboardInterrupt:
        save_state()
        raise
    bar.finish(f"loss {counters['losses'].get('loss', float('nan')):.4f}")
    out.mkdir(parents=True, exist_ok=True)
    save_encoder(model, out / ENCODER_FILE)
    meta = CheckpointMeta(
        kind=PRETRAIN_KIND,
        name=f"{config.name}-pretrain",
        config_toml=dumps_toml(config),
        feature_set_version=None,
        crop_set_version=None,
        split=split,
        training_sources=tuple(sorted(lake.manifest.committed_ids())),
        validation={k: round(v, 6) for k, v in counters["losses"].items()},
        extra={
            "stage": "pretrain",
            "modalities": list(settings.modalities),
            "encoder": json.loads(json.dumps(config.encoder.__dict__)),
            "image_size": settings.image_size,
            "steps": counters["step"],
            "scenes": len(scenes),
            "split_test_scenes": scenes_fingerprint(role_scenes(lake, split, "test")),
        },
        run={"device": device.type, "train_samples_per_s": round(timer.samples_per_s, 2)},
    )
    seen = TrainingPicks.of(scene_picks(lake, scenes), ())
    written = write_checkpoint(out, meta, [ENCODER_FILE], training_picks=seen)
    resume.remove()
    return written
