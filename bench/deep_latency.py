"""Inference latency of the deep model, beside a bare ViT of the same token count, and training speed.

    python bench/deep_latency.py [--config cpu-small|base|PATH] [--batch 128] [--repeats 3]
                                 [--sizes 96,144,224] [--compile] [--device auto|cpu|cuda|mps]
                                 [--bf16 | --no-bf16] [--goal-ms 60] [--train-steps 5]

For a batch of ``--batch`` pick candidates, with 1, 2 and 3 visual modalities (RGB; RGB and depth;
RGB, depth and the pick-location image) at each size: the median wall time of the whole pick-success
network (encoder, pick embedding, cross-attention, head) and, in the same run, of a bare ViT of the
same shape fed one RGB image with as many patches (``(3, S, n * S)``), and their ratio. Then the
training throughput (samples/s of forward, backward and AdamW steps) of the config at its own size.

Device: CUDA, MPS or the CPU, whichever torch finds (`pick_device`), or the one ``--device`` names
(CUDA asked for and absent: exit 2 with the reason); on CUDA under bf16 autocast (the config's
``bf16`` unless ``--bf16`` / ``--no-bf16`` says), compiled with ``--compile``, timed after
``torch.cuda.synchronize``. ``--goal-ms`` prints whether 3 modalities at the largest size met it and
exits 1 when they did not (`bench/gpu_check.sh` runs it so). The paper (A10G, batch 128, 224 px,
ViT-B): 197 / 409 / 687 ms for 1 / 2 / 3 modalities. Goals: 3 modalities at 224 px within 60 ms on
an H100 with bf16 (``--config base``); on the CPU, the model within 1.2x of the bare ViT (the head
adds little to the encoder).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from functools import partial
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F

from pickeval.errors import ModelError
from pickeval.models.deep.config import load_deep_config
from pickeval.models.deep.encoder import IMAGE_CHANNELS, MultiViT
from pickeval.models.deep.inputs import model_feature_names
from pickeval.models.deep.model import build_net
from pickeval.models.deep.net import encoder_config
from pickeval.models.deep.training import autocast, make_optimizer, pick_device

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from pickeval.models.deep.config import DeepConfig

SETS = (("rgb",), ("rgb", "depth"), ("rgb", "depth", "pick_location"))


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def timed(fn: Callable[[], object], device: torch.device, repeats: int) -> float:
    """Median seconds of ``fn`` after one warm-up call."""
    fn()
    _sync(device)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def forward(
    net: torch.nn.Module,
    inputs: dict[str, torch.Tensor],
    features: torch.Tensor | None,
    device: torch.device,
    bf16: bool,
) -> object:
    with torch.inference_mode(), autocast(device, bf16=bf16):
        return net(inputs, features) if features is not None else net(inputs)


def images(
    modalities: tuple[str, ...], batch: int, size: int, device: torch.device
) -> dict[str, torch.Tensor]:
    return {m: torch.randn(batch, IMAGE_CHANNELS[m], size, size, device=device) for m in modalities}


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--config", default=None, help="default: base on CUDA, cpu-small elsewhere")
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", default="96,144,224")
    parser.add_argument("--train-steps", type=int, default=5, help="0: no training measurement")
    parser.add_argument("--compile", action="store_true")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda", "mps"), default="auto")
    parser.add_argument(
        "--bf16", action=argparse.BooleanOptionalAction, default=None, help="default: the config's bf16"
    )
    parser.add_argument("--goal-ms", type=float, default=None, help="3 modalities at the largest size")
    args = parser.parse_args(argv)
    if args.batch < 1 or args.repeats < 1 or args.train_steps < 0:
        parser.error("--batch and --repeats must be at least 1, --train-steps at least 0")
    try:
        args.size_list = [int(s) for s in args.sizes.split(",")]
    except ValueError:
        parser.error(f"--sizes {args.sizes!r}: give sizes in px separated by commas, e.g. 96,224")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        device = pick_device(args.device)
    except ModelError as err:
        print(f"deep_latency: {err}", file=sys.stderr)
        return 2
    config = load_deep_config(args.config or ("base" if device.type == "cuda" else "cpu-small"))
    bf16 = config.bf16 if args.bf16 is None else args.bf16
    torch.manual_seed(0)
    threads = torch.get_num_threads()
    print(
        f"device {device.type}"
        + (f" ({torch.cuda.get_device_name()})" if device.type == "cuda" else f", {threads} threads")
        + f", torch {torch.__version__}, config {config.name} (dim {config.encoder.dim}, depth "
        f"{config.encoder.depth}), batch {args.batch}, median of {args.repeats}, "
        f"{'bf16 autocast' if bf16 and device.type == 'cuda' else 'float32'}, load {os.getloadavg()[0]:.1f}"
    )
    print(f"{'size':>5} {'modalities':<28} {'tokens':>6} {'model ms':>9} {'bare ViT ms':>11} {'ratio':>6}")
    features = torch.randn(args.batch, 2 * len(model_feature_names(config)), device=device)
    goal_s: float | None = None
    for size in args.size_list:
        for modalities in SETS:
            settings = {
                "finetune.modalities": list(modalities),
                "finetune.image_size": size,
                "finetune.crop_size": size,
            }
            variant = load_deep_config(config, overrides=settings)
            net = build_net(variant).to(device).eval()
            bare = MultiViT(encoder_config(variant, ("rgb",), size)).to(device).eval()
            if args.compile and device.type == "cuda":
                net = torch.compile(net)  # type: ignore[assignment]
                bare = torch.compile(bare)  # type: ignore[assignment]
            inputs = images(modalities, args.batch, size, device)
            wide = {"rgb": torch.randn(args.batch, 3, size, size * len(modalities), device=device)}

            model_s = timed(partial(forward, net, inputs, features, device, bf16), device, args.repeats)
            bare_s = timed(partial(forward, bare, wide, None, device, bf16), device, args.repeats)
            if size == max(args.size_list) and len(modalities) == len(SETS[-1]):
                goal_s = model_s
            tokens = len(modalities) * (size // config.encoder.patch_size) ** 2
            print(
                f"{size:>5} {'+'.join(modalities):<28} {tokens:>6} {1000 * model_s:>9.1f} "
                f"{1000 * bare_s:>11.1f} {model_s / bare_s:>6.2f}"
            )
    met = goal_s is not None and args.goal_ms is not None and 1000 * goal_s <= args.goal_ms
    if args.goal_ms is not None and goal_s is not None:
        print(
            f"goal: 3 modalities at {max(args.size_list)} px, batch {args.batch}: {1000 * goal_s:.1f} ms "
            f"against {args.goal_ms:g} ms on {device.type}: {'met' if met else 'NOT met'}"
        )
    if args.train_steps:
        train_speed(config, device, features, bf16=bf16, steps=args.train_steps)
    return 0 if args.goal_ms is None or met else 1


def train_speed(
    config: DeepConfig, device: torch.device, features: torch.Tensor, *, bf16: bool, steps: int
) -> None:
    """Training throughput at the config's own size and modalities (the model alone, no data)."""
    net = build_net(config).to(device).train()
    optimizer = make_optimizer([(net, 1.0)], learning_rate=1e-4, weight_decay=0.05)
    batch = config.finetune.batch_size
    inputs = images(config.finetune.modalities, batch, config.finetune.image_size, device)
    feats, labels = features[:batch], (torch.rand(batch, device=device) < 0.8).float()
    if feats.shape[0] < batch:
        feats = torch.randn(batch, features.shape[1], device=device)

    def train_step() -> object:
        with autocast(device, bf16=bf16):
            logit = net(inputs, feats)
        loss = F.binary_cross_entropy_with_logits(logit.float(), labels)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        optimizer.step()
        return loss

    step_s = timed(train_step, device, steps)
    print(
        f"training {config.name} ({'+'.join(config.finetune.modalities)}, {config.finetune.image_size} px, "
        f"batch {batch}): {batch / step_s:.1f} samples/s ({1000 * step_s:.0f} ms a step, model only, no data)"
    )


if __name__ == "__main__":
    sys.exit(main())
