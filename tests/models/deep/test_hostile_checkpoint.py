"""Deep checkpoints that could hurt the reader: a damaged safetensors file (was `SafetensorError`),
a header that lies about its length, a config that sets the memory (the network was built from it
before the weights were checked: dim 1024 / depth 64 took 42 s, then all memory), a config past the
bounds, standardisation missing (was `KeyError` at predict time), and `workers = 64` (as many
DataLoader processes, whatever the machine)."""

from __future__ import annotations

import os
import re
from typing import TYPE_CHECKING, Any, cast

import pytest

pytest.importorskip("torch", reason="torch is not installed")

import torch
from torch.utils.data import IterableDataset

from pickeval.config import dumps_toml, loads_config
from pickeval.errors import ModelError
from pickeval.models.checkpoint import read_checkpoint
from pickeval.models.deep import model as deep_model
from pickeval.models.deep.config import DeepConfig, load_deep_config
from pickeval.models.deep.data import loader
from pickeval.models.deep.model import WEIGHTS_FILE, DeepModel
from tests.adversarial._ckpt import placed, rehashed

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.models.deep.data import PickStream


def _config_of(folder: Path) -> DeepConfig:
    return loads_config(DeepConfig, read_checkpoint(folder).config_toml)


def _weights_edited(folder: Path, change: Any) -> Path:
    path = folder / WEIGHTS_FILE
    return rehashed(folder, edit=lambda _: path.write_bytes(change(path.read_bytes())))


@pytest.mark.parametrize(
    ("change", "said"),
    [
        (lambda raw: raw[: len(raw) // 2], "not a sound safetensors file"),
        (lambda raw: (2**63).to_bytes(8, "little") + raw[8:], "header length"),
        (lambda raw: b"\x05\x00\x00\x00\x00\x00\x00\x00[[[[[" + raw[13:], "not a sound safetensors file"),
        (lambda raw: raw[:8] + raw[8:].replace(b'"F32"', b'"X99"', 1), "dtype"),
    ],
    ids=["truncated", "header length past the file", "header not an object", "unknown dtype"],
)
def test_a_damaged_weights_file_is_one_line(
    change: Any, said: str, tiny_checkpoint: Path, tmp_path: Path
) -> None:
    folder = _weights_edited(placed(tiny_checkpoint, tmp_path / "bad"), change)
    with pytest.raises(ModelError, match=said) as err:
        DeepModel.load(folder)
    assert str(folder / WEIGHTS_FILE) in str(err.value) and "\n" not in str(err.value)


def test_a_config_that_sets_the_memory_is_refused_before_the_network_is_built(
    tiny_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    big = load_deep_config(
        _config_of(tiny_checkpoint),
        overrides={"encoder.dim": 1024, "encoder.depth": 32, "encoder.mlp_ratio": 8, "encoder.heads": 16},
    )
    folder = rehashed(placed(tiny_checkpoint, tmp_path / "big"), config_toml=dumps_toml(big))
    built: list[str] = []
    real = deep_model.build_net

    def recording(config: DeepConfig) -> Any:
        built.append(torch.empty(0).device.type)  # the device a network is built on here
        return real(config)

    monkeypatch.setattr(deep_model, "build_net", recording)
    with pytest.raises(ModelError, match="do not fit the network its config builds") as err:
        DeepModel.load(folder)
    assert built == ["meta"]  # shapes only: nothing was allocated for the 1024-wide network
    assert "\n" not in str(err.value)


def test_a_config_past_the_bounds_is_refused(tiny_checkpoint: Path, tmp_path: Path) -> None:
    text = read_checkpoint(tiny_checkpoint).config_toml
    deep = re.sub(r"(?m)^depth = 2$", "depth = 64", text, count=1)
    assert deep != text
    folder = rehashed(placed(tiny_checkpoint, tmp_path / "deep"), config_toml=deep)
    with pytest.raises(ModelError, match="its config no longer loads"):
        DeepModel.load(folder)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("feature_mean", None),
        ("feature_std", None),
        ("feature_mean", "nan"),
        ("feature_mean", [0.5]),
        ("feature_std", "zeros"),
    ],
    ids=["mean missing", "std missing", "mean a string", "mean too short", "std of zeros"],
)
def test_missing_or_broken_standardisation_is_refused_at_load(
    field: str, value: object, tiny_checkpoint: Path, tmp_path: Path
) -> None:
    extra = dict(read_checkpoint(tiny_checkpoint).extra)
    if value is None:
        del extra[field]
    elif value == "zeros":
        extra[field] = [0.0] * len(extra[field])
    else:
        extra[field] = value
    folder = rehashed(placed(tiny_checkpoint, tmp_path / "bad"), extra=extra)
    with pytest.raises(ModelError, match=f"extra.{field} is missing or not") as err:
        DeepModel.load(folder)
    assert "\n" not in str(err.value)


def test_dataloader_workers_are_bounded_by_the_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    class Empty(IterableDataset[Any]):
        def __iter__(self) -> Any:
            return iter(())

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert loader(cast("PickStream", Empty()), workers=64).num_workers == 2
    assert loader(cast("PickStream", Empty()), workers=1).num_workers == 1
    assert loader(cast("PickStream", Empty()), workers=0).num_workers == 0
