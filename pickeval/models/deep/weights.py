"""Loading MultiMAE encoder weights: an official checkpoint, an in-domain pretraining, or a state dict.

`load_multimae` reads a ``.safetensors`` file or a ``torch.save`` file through
``torch.load(weights_only=True)`` (tensors and plain containers only: no object is ever unpickled),
unwraps the official top-level ``'model'`` dict, and checks the keys strictly against the config:

- decoder keys (``output_adapters.*``) of a pretraining checkpoint are skipped, with a note;
- input adapters of modalities the config leaves out are skipped, with a note (finetune on RGB only
  from an RGB-depth-semantics pretraining);
- a modality of the config without an adapter in the checkpoint is refused unless it is listed in
  ``fresh_modalities`` (the pick-location image, which no pretraining sees): it keeps its fresh init;
- a stored ``pos_emb`` of another grid (a checkpoint of another image size) is interpolated (bicubic) to
  the config's grid, as the official finetuning does (``interpolate_pos_embed_multimae``); with a note;
- any other missing or unexpected key, or a shape that differs, is a `ModelError` listing them all.

The notes end up in ``encoder.load_notes``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F

from pickeval.errors import ConfigError, ModelError
from pickeval.models.deep.encoder import MultiViT

if TYPE_CHECKING:
    from collections.abc import Iterable

    from pickeval.models.deep.encoder import EncoderConfig

StateSource = Path | str | Mapping[str, torch.Tensor]
_SHOWN = 8  # keys listed per kind of problem; the rest is counted


def read_state_dict(source: StateSource) -> tuple[dict[str, torch.Tensor], str]:
    """``(state dict, name for messages)`` from a file or a mapping; unwraps a top-level ``'model'``."""
    if isinstance(source, Mapping):
        state, name = dict(source), "the given state dict"
    else:
        path = Path(source)
        name = str(path)
        if not path.is_file():
            msg = f"{path}: no such weights file; pass a .safetensors file or a torch.save state dict"
            raise ModelError(msg)
        state = _read_file(path)
    inner = state.get("model")
    if isinstance(inner, Mapping):
        state = dict(inner)
    bad = [k for k, v in state.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if bad:
        msg = (
            f"{name}: entries {_listed(map(str, bad))} are not tensors; "
            "expected a state dict (or {'model': state dict})"
        )
        raise ModelError(msg)
    return state, name


def _read_file(path: Path) -> dict[str, torch.Tensor]:
    if path.suffix == ".safetensors":
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        try:
            return dict(load_file(str(path), device="cpu"))
        except (SafetensorError, OSError, ValueError) as err:
            msg = f"{path}: not a readable safetensors file ({err})"
            raise ModelError(msg) from err
    try:
        loaded = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises UnpicklingError, RuntimeError or EOFError here
        msg = (
            f"{path}: cannot be read as tensors only ({type(err).__name__}: {str(err).splitlines()[0]}); "
            "if it holds other Python objects (training arguments, an optimizer), save just its 'model' "
            "state dict, or convert it to .safetensors, where you trust the file"
        )
        raise ModelError(msg) from err
    if not isinstance(loaded, Mapping):
        msg = f"{path}: holds a {type(loaded).__name__}, not a state dict"
        raise ModelError(msg)
    return dict(loaded)


def _listed(keys: Iterable[str]) -> str:
    items = sorted(keys)
    shown = ", ".join(items[:_SHOWN])
    return shown + (f" and {len(items) - _SHOWN} more" if len(items) > _SHOWN else "")


def _adapter_of(key: str) -> str | None:
    parts = key.split(".")
    return parts[1] if parts[0] == "input_adapters" and len(parts) > 2 else None


def load_multimae(
    source: StateSource, config: EncoderConfig, *, fresh_modalities: Iterable[str] = ()
) -> MultiViT:
    """A `MultiViT` of ``config`` with the weights of ``source`` (see the module doc for the checks)."""
    fresh = set(fresh_modalities)
    if not fresh <= set(config.modalities):
        others = sorted(fresh - set(config.modalities))
        msg = f"fresh_modalities {others} are not modalities of the encoder config"
        raise ConfigError(msg)
    state, name = read_state_dict(source)
    model = MultiViT(config)
    expected = model.state_dict()
    notes: list[str] = []

    decoder_keys = [k for k in state if k.startswith("output_adapters.")]
    if decoder_keys:
        notes.append(
            f"{name}: skipped {len(decoder_keys)} decoder (output adapter) tensors of the pretraining"
        )
    stored = {a for k in state if (a := _adapter_of(k)) is not None}
    unused = sorted(stored - set(config.modalities))
    if unused:
        notes.append(
            f"{name}: skipped the input adapters of {', '.join(unused)} (not modalities of the config)"
        )
    absent = [m for m in config.modalities if m not in stored]
    refused = [m for m in absent if m not in fresh]
    if refused:
        msg = (
            f"{name}: has no input adapter for {', '.join(refused)} "
            f"(it has: {', '.join(sorted(stored)) or 'none'}); "
            "pretrain with these modalities, or leave them out of the modalities"
        )
        raise ModelError(msg)
    for m in absent:
        notes.append(f"{name}: no input adapter for {m}; it starts from a fresh initialisation")

    kept = {
        k: v
        for k, v in state.items()
        if not k.startswith("output_adapters.") and _adapter_of(k) not in unused
    }
    wanted = {k for k in expected if _adapter_of(k) not in absent}
    missing = wanted - kept.keys()
    unexpected = kept.keys() - expected.keys()
    mismatched: list[str] = []
    for key in sorted(wanted & kept.keys()):
        have, want = kept[key].shape, expected[key].shape
        if have == want:
            continue
        if key.endswith(".pos_emb") and len(have) == 4 and have[:2] == want[:2]:
            embedding = kept[key].to(torch.float32)
            kept[key] = F.interpolate(embedding, size=tuple(want[2:]), mode="bicubic", align_corners=False)
            notes.append(f"{name}: {key} interpolated from {have[2]} x {have[3]} to {want[2]} x {want[3]}")
            continue
        mismatched.append(f"{key} {tuple(have)} vs {tuple(want)}")
    if missing or unexpected or mismatched:
        problems = [
            f"missing keys: {_listed(missing)}" if missing else "",
            f"unexpected keys: {_listed(unexpected)}" if unexpected else "",
            f"shapes (checkpoint vs config): {'; '.join(mismatched[:_SHOWN])}" if mismatched else "",
        ]
        shape = f"dim {config.dim}, depth {config.depth}, modalities {', '.join(config.modalities)}"
        msg = (
            f"{name}: does not fit the encoder config ({shape}): {'; '.join(p for p in problems if p)}; "
            "set the config to the checkpoint's shape"
        )
        raise ModelError(msg)
    own = model.state_dict()
    own.update({k: kept[k] for k in wanted})
    model.load_state_dict(own, strict=True)
    model.load_notes = tuple(notes)
    return model
