"""What both training stages share: device, precision, seeds, the optimiser, progress and resuming.

- Device: CUDA, else Apple's MPS, else the CPU (`pick_device`; a config may name one). On CUDA the
  forward pass runs under bf16 autocast and the model is compiled (`torch.compile`); elsewhere in
  float32, uncompiled (compiling on a 2-core CPU costs more than it saves on a short run).
- Seeds: Python, NumPy and torch from the config's seed (`seed_everything`); the data order is
  seeded separately per epoch (:mod:`pickeval.models.deep.data`), so a run is reproducible on a device.
- Optimiser: AdamW with a linear warm-up and a cosine decay over the run's planned steps; gradients
  clipped at norm 1; no weight decay on biases, norms, embeddings and tokens.
- Progress: through pickeval's `Progress` protocol (pickeval.engine): one bar over the planned steps,
  its detail the loss, samples/s and the time left.
- Resuming: `ResumeState` writes the model, the optimiser's moments and the loop's counters to
  ``<out>.partial/`` (safetensors and JSON, nothing pickled) at most every ``checkpoint_every_s``
  and whenever the run stops. A run started with the same arguments finds it and continues from
  the step it reached: the data of the interrupted epoch are replayed up to that step without
  training on them, so the resumed run ends in the same state as one never interrupted (bitwise on
  the CPU; on CUDA up to the non-determinism of its kernels).
"""

from __future__ import annotations

import json
import math
import random
import shutil
import time
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from pickeval.engine import NULL_PROGRESS
from pickeval.errors import ModelError

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.engine import Progress

__all__ = [
    "ResumeState",
    "StepTimer",
    "autocast",
    "make_optimizer",
    "maybe_compile",
    "pick_device",
    "seed_everything",
    "set_learning_rate",
]

RESUME_FORMAT_VERSION = 1


def pick_device(preference: str = "auto") -> torch.device:
    """The device named, or the best one present (CUDA, MPS, CPU); `ModelError` when it is absent."""
    if preference == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        mps = getattr(torch.backends, "mps", None)
        if mps is not None and mps.is_available():
            return torch.device("mps")
        return torch.device("cpu")
    if preference == "cuda" and not torch.cuda.is_available():
        msg = "device 'cuda' was asked for and torch finds no CUDA device; set device = 'auto'"
        raise ModelError(msg)
    return torch.device(preference)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def autocast(device: torch.device, *, bf16: bool) -> AbstractContextManager[Any]:
    """bf16 autocast on CUDA; nothing elsewhere."""
    if bf16 and device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.bfloat16)
    return nullcontext()


def maybe_compile(module: torch.nn.Module, device: torch.device, *, enabled: bool) -> torch.nn.Module:
    if enabled and device.type == "cuda":
        compiled: torch.nn.Module = torch.compile(module)  # type: ignore[assignment]
        return compiled
    return module


def set_threads(threads: int) -> None:
    if threads > 0:
        torch.set_num_threads(threads)


def _no_decay(name: str, param: torch.Tensor) -> bool:
    """Biases, norms, tokens and the adapters' embeddings: no weight decay (as MultiMAE)."""
    leaf = name.rsplit(".", 2)
    return param.ndim <= 1 or "global_tokens" in name or leaf[-1] == "pos_emb" or "class_emb" in leaf


def make_optimizer(
    groups: list[tuple[torch.nn.Module, float]], *, learning_rate: float, weight_decay: float
) -> torch.optim.AdamW:
    """AdamW over the trainable parameters of each ``(module, lr scale)``; each group remembers its
    base rate (``base_lr``) for `set_learning_rate`."""
    params: list[dict[str, Any]] = []
    for module, scale in groups:
        decay: list[torch.Tensor] = []
        plain: list[torch.Tensor] = []
        for name, param in module.named_parameters():
            if param.requires_grad:
                (plain if _no_decay(name, param) else decay).append(param)
        for chosen, wd in ((decay, weight_decay), (plain, 0.0)):
            if chosen:
                rate = learning_rate * scale
                params.append({"params": chosen, "weight_decay": wd, "lr": rate, "base_lr": rate})
    return torch.optim.AdamW(params, lr=learning_rate, betas=(0.9, 0.95))


def set_learning_rate(optimizer: torch.optim.Optimizer, step: int, *, total: int, warmup: int) -> None:
    """Linear warm-up over ``warmup`` steps, then a cosine decay to 0 at step ``total``."""
    if step < warmup:
        factor = (step + 1) / warmup
    else:
        progress = (step - warmup) / max(total - warmup, 1)
        factor = 0.5 * (1.0 + math.cos(math.pi * min(progress, 1.0)))
    for group in optimizer.param_groups:
        group["lr"] = group["base_lr"] * factor


@dataclass
class StepTimer:
    """Loss, samples/s and time left for the progress bar's detail."""

    total_steps: int
    started: float = field(default_factory=time.monotonic)
    samples: int = 0
    steps: int = 0
    loss: float = float("nan")

    def update(self, loss: float, samples: int) -> str:
        self.steps += 1
        self.samples += samples
        self.loss = loss if math.isnan(self.loss) else 0.9 * self.loss + 0.1 * loss
        elapsed = max(time.monotonic() - self.started, 1e-9)
        rate = self.samples / elapsed
        left = (self.total_steps - self.steps) * elapsed / self.steps if self.total_steps > self.steps else 0
        return f"loss {self.loss:.4f}, {rate:.1f} samples/s, ETA {_duration(left)}"

    @property
    def samples_per_s(self) -> float:
        return self.samples / max(time.monotonic() - self.started, 1e-9)


def _duration(seconds: float) -> str:
    seconds = int(seconds)
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    return f"{seconds // 60}m{seconds % 60:02d}s"


def _optimizer_tensors(optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    state = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, Any] = {"groups": [], "state": {}}
    for index, moments in state["state"].items():
        entry: dict[str, Any] = {}
        for key, value in moments.items():
            if isinstance(value, torch.Tensor) and value.ndim > 0:
                tensors[f"{index}.{key}"] = value.detach().cpu().contiguous()
            else:
                entry[key] = float(value.item() if isinstance(value, torch.Tensor) else value)
        scalars["state"][str(index)] = entry
    scalars["groups"] = [{k: v for k, v in g.items() if k != "params"} for g in state["param_groups"]]
    return tensors, scalars


def _restore_optimizer(
    optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], scalars: dict[str, Any]
) -> None:
    state = optimizer.state_dict()
    restored: dict[int, dict[str, Any]] = {}
    for index_text, entry in scalars["state"].items():
        index = int(index_text)
        moments: dict[str, Any] = {k: torch.tensor(v, dtype=torch.float32) for k, v in entry.items()}
        for key, value in tensors.items():
            owner, _, name = key.partition(".")
            if int(owner) == index:
                moments[name] = value
        restored[index] = moments
    groups = [
        {**saved, "params": g["params"]}
        for saved, g in zip(scalars["groups"], state["param_groups"], strict=True)
    ]
    optimizer.load_state_dict({"state": restored, "param_groups": groups})


class ResumeState:
    """The resumable state of one run in ``<out>.partial/`` (see the module docstring).

    ``fingerprint`` names what the run depends on (config, split, data, init); a partial state of a
    different fingerprint is refused rather than continued."""

    def __init__(self, out: Path, fingerprint: str, *, every_s: float) -> None:
        self.folder = out.with_name(out.name + ".partial")
        self.fingerprint = fingerprint
        self.every_s = every_s
        self.last = time.monotonic()

    def exists(self) -> bool:
        return (self.folder / "state.json").is_file()

    def due(self) -> bool:
        return time.monotonic() - self.last >= self.every_s

    def save(
        self,
        modules: dict[str, torch.nn.Module | dict[str, torch.Tensor]],
        optimizer: torch.optim.Optimizer,
        counters: dict[str, Any],
    ) -> None:
        """Write every module's weights, the optimiser and ``counters``; the JSON last, atomically."""
        self.folder.mkdir(parents=True, exist_ok=True)
        for name, module in modules.items():
            weights = module.state_dict() if isinstance(module, torch.nn.Module) else module
            save_file(
                {k: v.detach().cpu().contiguous() for k, v in weights.items()},
                str(self.folder / f"{name}.safetensors"),
            )
        tensors, scalars = _optimizer_tensors(optimizer)
        save_file(tensors, str(self.folder / "optimizer.safetensors"))
        body = {
            "format_version": RESUME_FORMAT_VERSION,
            "fingerprint": self.fingerprint,
            "optimizer": scalars,
            "counters": counters,
            "modules": sorted(modules),
        }
        tmp = self.folder / ".state.json.tmp"
        tmp.write_text(json.dumps(body))
        tmp.replace(self.folder / "state.json")
        self.last = time.monotonic()

    def load(
        self, modules: dict[str, torch.nn.Module], optimizer: torch.optim.Optimizer
    ) -> tuple[dict[str, Any], dict[str, dict[str, torch.Tensor]]]:
        """Restore ``modules`` and ``optimizer``; returns the counters and the saved tensors of names
        that are not modules (the best weights so far)."""
        try:
            body = json.loads((self.folder / "state.json").read_text())
        except (OSError, json.JSONDecodeError) as err:
            msg = f"{self.folder}: the partial run cannot be read ({err}); delete the folder to start over"
            raise ModelError(msg) from err
        if body.get("format_version") != RESUME_FORMAT_VERSION or body.get("fingerprint") != self.fingerprint:
            msg = (
                f"{self.folder}: a partial run of another config, split or pickeval version; delete the "
                "folder to start over, or rerun with the arguments it was started with"
            )
            raise ModelError(msg)
        extra: dict[str, dict[str, torch.Tensor]] = {}
        for name in body["modules"]:
            weights = load_file(str(self.folder / f"{name}.safetensors"))
            if name in modules:
                modules[name].load_state_dict(weights)
            else:
                extra[name] = weights
        _restore_optimizer(
            optimizer, load_file(str(self.folder / "optimizer.safetensors")), body["optimizer"]
        )
        return dict(body["counters"]), extra

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


def progress_or_null(progress: Progress | None) -> Progress:
    return progress if progress is not None else NULL_PROGRESS
