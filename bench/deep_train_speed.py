"""Where a deep finetuning step's time goes, and training samples/s before and after the data-path
changes, measured in one run at the same settings.

    python bench/deep_train_speed.py [--lake LAKE] [--scenes 120] [--config cpu-small] [--steps 8]
                                     [--samples 96] [--threads N] [--loop-only]

Without ``--lake`` it simulates a lake of two item cells (``--scenes`` scenes each), ingests it,
computes the features and the config's crops and a split (``default``); with one, it uses that lake's
split ``default`` and crops. Then, at the config's settings (``cpu-small``: R-D-P at 96 px, batch 32,
augmentation on):

- the parts, each alone, per sample: reading and decoding the crops table's rows (and normalising
  them), re-cutting augmented crops from the native scenes (reading and decoding the scene images
  included), each with the data path before (``finetune.fast_data = false``: scattered scene reads,
  torch per crop) and after (row-group reads, numpy per crop); collating a batch; and the network's
  forward + backward + AdamW step, with the share of that step spent in attention
  (`torch.profiler`, the scaled-dot-product kernels);
- the training loop end to end (the DataLoader with the config's workers, forward, backward, AdamW)
  for ``--steps`` steps after the first batch, before and after, in the same process; the ratio of
  the two is the figure. ``--threads`` sets torch's threads for both (the config's ``threads``);
  ``--loop-only`` skips the parts.

Both loops see the same picks in the same order (same seed) and train the same network; the bench
prints the machine's load beside the numbers, since the CPU is shared.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from pickeval.features import FeatureConfig, compute_features
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.models.contract import labels_of
from pickeval.models.deep.config import DeepConfig, load_deep_config
from pickeval.models.deep.data import PickStream, collate, loader, usable_for
from pickeval.models.deep.inputs import model_features
from pickeval.models.deep.model import build_net
from pickeval.models.deep.training import make_optimizer, set_threads
from pickeval.sim.config import load_cell_config
from pickeval.sim.fleet import fleet_configs, simulate
from pickeval.splits import make_split, read_split


def build_lake(root: Path, *, scenes: int, crop_size: int) -> Path:
    """Two simulated item cells, ingested, with features, crops (and the native view) and a split."""
    configs = fleet_configs([load_cell_config("item-cell.toml")], cells=2)
    simulate(configs, root / "logs", scenes=scenes)
    lake = root / "lake"
    ingest([root / "logs"], lake, options=IngestOptions(workers=1))
    compute_features(lake, FeatureConfig(crop_size=crop_size, native_view=True, workers=1))
    make_split(lake)
    return lake


def _stream(lake: Lake, config: DeepConfig, *, augment: bool) -> PickStream:
    settings = config.finetune
    usable = usable_for(lake, settings)
    split = read_split(lake, "default")
    ids = sorted(
        p
        for p, r in zip(split["pick_id"].to_pylist(), split["role"].to_pylist(), strict=True)
        if r == "train" and p in usable
    )
    raw = model_features(lake, ids, config)
    mean, std = raw.statistics()
    labels = labels_of(lake, ids)[0].astype(np.float32)
    aug = load_deep_config(config, overrides={"finetune.augment": augment})
    return PickStream(
        lake.path,
        ids,
        usable,
        raw.standardised(mean, std),
        labels,
        aug.finetune,
        train=True,
        seed=config.seed,
    )


def per_sample(stream: PickStream, *, limit: int) -> float:
    """Seconds per sample of the stream's sample generator alone (no collation)."""
    samples = stream._augmented() if stream.augment else stream._from_table()
    started = time.perf_counter()
    n = 0
    for _ in samples:
        n += 1
        if n >= limit:
            break
    return (time.perf_counter() - started) / max(n, 1)


def step_parts(config: DeepConfig, stream: PickStream) -> tuple[float, float, float]:
    """Seconds of collating one batch, of one training step, and the share of the step in attention."""
    samples = []
    for sample in stream._from_table():
        samples.append(sample)
        if len(samples) == config.finetune.batch_size:
            break
    started = time.perf_counter()
    for _ in range(5):
        batch = collate(samples, stream.features, stream.labels)
    collate_s = (time.perf_counter() - started) / 5
    net = build_net(config).train()
    optimizer = make_optimizer([(net, 1.0)], learning_rate=1e-4, weight_decay=0.05)

    def step() -> None:
        logit = net(batch.images, batch.features)
        loss = F.binary_cross_entropy_with_logits(logit, batch.labels)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        optimizer.step()

    step()
    started = time.perf_counter()
    for _ in range(3):
        step()
    step_s = (time.perf_counter() - started) / 3
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        step()
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    attention = sum(
        e.self_cpu_time_total for e in events if "scaled_dot_product" in e.key or "_flash_attention" in e.key
    )
    return collate_s, step_s, attention / total if total else float("nan")


def train_loop(lake: Lake, config: DeepConfig, *, steps: int) -> tuple[int, float]:
    """Samples and seconds of the finetuning loop (the DataLoader with the config's workers, forward,
    backward, AdamW) over ``steps`` steps, epoch after epoch, not counting each epoch's first batch
    (the workers' start)."""
    stream = _stream(lake, config, augment=config.finetune.augment)
    net = build_net(config).train()
    optimizer = make_optimizer([(net, 1.0)], learning_rate=1e-4, weight_decay=0.05)
    n, seconds, done = 0, 0.0, 0
    while done < steps:
        started = time.perf_counter()
        for index, batch in enumerate(loader(stream, workers=config.workers)):
            if index == 0:
                started = time.perf_counter()
                continue
            logit = net(batch.images, batch.features)
            loss = F.binary_cross_entropy_with_logits(logit, batch.labels)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()  # type: ignore[no-untyped-call]
            optimizer.step()
            n += int(batch.labels.shape[0])
            done += 1
            if done >= steps:
                break
        seconds += time.perf_counter() - started
        stream.epoch += 1
    return n, seconds


def print_parts(lake: Lake, before: DeepConfig, after: DeepConfig, *, samples: int) -> None:
    """The table of the parts, per sample and per batch."""
    parts = {
        (path, label): per_sample(_stream(lake, variant, augment=path == "augmented"), limit=samples)
        for path in ("table", "augmented")
        for label, variant in (("before", before), ("after", after))
    }
    collate_s, step_s, attention = step_parts(before, _stream(lake, before, augment=False))
    batch = before.finetune.batch_size
    print(f"{'part':<52} {'ms / sample':>11} {'ms / batch':>10}")
    for name, seconds in (
        ("crops table: read, decode, normalise (before)", parts["table", "before"]),
        ("crops table: read, decode, normalise (after)", parts["table", "after"]),
        ("augmented: scenes read + decoded, re-cut (before)", parts["augmented", "before"]),
        ("augmented: scenes read + decoded, re-cut (after)", parts["augmented", "after"]),
        ("collate a batch", collate_s / batch),
        (f"forward + backward + AdamW (attention {100 * attention:.0f} %)", step_s / batch),
    ):
        print(f"{name:<52} {1000 * seconds:>11.2f} {1000 * seconds * batch:>10.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lake", type=Path, default=None)
    parser.add_argument("--scenes", type=int, default=120, help="scenes per cell of a simulated lake")
    parser.add_argument("--config", default="cpu-small")
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--samples", type=int, default=96, help="samples timed per data part")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: the config's)")
    parser.add_argument("--loop-only", action="store_true", help="the training loop alone, not the parts")
    args = parser.parse_args()
    config = load_deep_config(args.config)
    if args.threads is not None:
        config = load_deep_config(config, overrides={"threads": args.threads})
    set_threads(config.threads)
    with tempfile.TemporaryDirectory() as tmp:
        path = args.lake or build_lake(Path(tmp), scenes=args.scenes, crop_size=config.finetune.crop_size)
        lake = Lake(path)
        before = load_deep_config(config, overrides={"finetune.fast_data": False})
        after = load_deep_config(config, overrides={"finetune.fast_data": True})
        print(
            f"config {config.name} ({'+'.join(config.finetune.modalities)}, {config.finetune.image_size} px, "
            f"batch {config.finetune.batch_size}, workers {config.workers}), torch {torch.__version__}, "
            f"{torch.get_num_threads()} threads, load {os.getloadavg()[0]:.1f}"
        )
        if not args.loop_only:
            print_parts(lake, before, after, samples=args.samples)
        # Alternated, twice, so that a change of the machine's load falls on both alike.
        totals = {"before": [0, 0.0], "after": [0, 0.0]}
        for _ in range(2):
            for label, variant in (("before", before), ("after", after)):
                n, seconds = train_loop(lake, variant, steps=args.steps)
                totals[label][0] += n
                totals[label][1] += seconds
        rates = {label: n / seconds for label, (n, seconds) in totals.items()}
        print(
            f"training loop: before {rates['before']:.1f} samples/s, after {rates['after']:.1f} samples/s, "
            f"ratio {rates['after'] / rates['before']:.2f}x (load {os.getloadavg()[0]:.1f})"
        )


if __name__ == "__main__":
    main()
