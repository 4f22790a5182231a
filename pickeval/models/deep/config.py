"""``DeepConfig``: every knob of the deep model (encoder, pretraining, finetuning, execution).

A TOML file holds the fields at top level or under ``[deep]``, with the tables ``[encoder]``,
``[pretrain]``, ``[finetune]`` and ``[fused]``; the shipped configs (`CONFIG_NAMES`: ``tiny``,
``cpu-small``, ``base``, ``fused-cpu-small``) live in ``pickeval/models/deep/configs/``.
`load_deep_config` takes a shipped name or a path, with dotted overrides
(``{"finetune.pooling": "mean"}``) checked like the file, which is how an ablation plan varies one
thing at a time.

Modality names are the encoder's: ``rgb``, ``depth``, ``semseg`` (the crops' ``semantic`` map),
``pick_location`` and ``native`` (the camera's own RGB pixels at the pick point, the crops' ``native``
rows, with an inside-the-image mask). The pick-location image and the native view are finetuning
inputs only (pretraining sees scenes, which have no pick), so they never have to be among the
pretrained modalities; the native view's patch projection starts from the pretrained RGB one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

from pickeval.config import Range, check_fields, load_config
from pickeval.errors import ConfigError, ModelError
from pickeval.features.registry import FEATURE_NAMES
from pickeval.models.contract import check_inputs
from pickeval.schemas.classes import SEMANTIC_CLASSES

if TYPE_CHECKING:
    from collections.abc import Mapping

__all__ = [
    "CONFIG_NAMES",
    "SCENE_MODALITIES",
    "VISUAL_MODALITIES",
    "DeepConfig",
    "EncoderSettings",
    "FinetuneSettings",
    "FusedSettings",
    "PretrainSettings",
    "load_deep_config",
]

VISUAL_MODALITIES: tuple[str, ...] = ("rgb", "depth", "semseg", "pick_location", "native")
PICK_MODALITIES: tuple[str, ...] = ("pick_location", "native")  # exist only around a pick
SCENE_MODALITIES: tuple[str, ...] = ("rgb", "depth", "semseg")  # what a scene (pretraining) has
CROP_COLUMN: dict[str, str] = {
    "rgb": "rgb",
    "depth": "depth",
    "semseg": "semantic",
    "pick_location": "pick_location",
    "native": "rgb",  # of the crops' native rows
}
CONFIG_NAMES: tuple[str, ...] = ("tiny", "cpu-small", "base", "fused-cpu-small")
SEMSEG_CLASSES = len(SEMANTIC_CLASSES) + 1  # crops store class + 1, 0 background


def _check_modalities(where: str, modalities: tuple[str, ...], allowed: tuple[str, ...]) -> None:
    unknown = [m for m in modalities if m not in allowed]
    if unknown or not modalities or len(set(modalities)) != len(modalities):
        msg = f"{where} = {list(modalities)}: give distinct modalities among {', '.join(allowed)}"
        raise ConfigError(msg)


@dataclass(frozen=True)
class EncoderSettings:
    """The MultiViT's shape (see `pickeval.models.deep.encoder.EncoderConfig`)."""

    dim: Annotated[int, Range(8, 1280)] = 192  # ViT-H; the bounds keep a network in memory
    depth: Annotated[int, Range(1, 32)] = 4
    heads: Annotated[int, Range(1, 64)] = 3
    patch_size: Annotated[int, Range(2, 64)] = 16
    mlp_ratio: Annotated[float, Range(0.5, 8)] = 4.0
    class_embed_dim: Annotated[int, Range(1, 1024)] = 64
    semseg_classes: Annotated[int, Range(2, 1024)] = SEMSEG_CLASSES
    num_global_tokens: Annotated[int, Range(1, 16)] = 1

    def __post_init__(self) -> None:
        check_fields(self)
        if self.dim % self.heads:
            msg = f"encoder.dim = {self.dim} must be a multiple of encoder.heads = {self.heads}"
            raise ConfigError(msg)


@dataclass(frozen=True)
class PretrainSettings:
    """In-domain MultiMAE pretraining on the lake's scene images."""

    modalities: tuple[str, ...] = SCENE_MODALITIES
    image_size: Annotated[int, Range(16, 1024)] = 96
    steps: Annotated[int, Range(1, 10_000_000)] = 400
    batch_size: Annotated[int, Range(1, 65_536)] = 32
    learning_rate: Annotated[float, Range(0, 1, min_open=True)] = 1e-3
    weight_decay: Annotated[float, Range(0, 10)] = 0.05
    warmup_steps: Annotated[int, Range(0, 1_000_000)] = 20
    visible_share: Annotated[float, Range(0, 1, min_open=True, max_open=True)] = 1 / 6
    dirichlet_alpha: Annotated[float, Range(0, 100, min_open=True)] = 1.0
    decoder_dim: Annotated[int, Range(8, 1280)] = 128
    decoder_depth: Annotated[int, Range(0, 32)] = 2  # blocks after each decoder's cross-attention
    decoder_heads: Annotated[int, Range(1, 64)] = 4

    def __post_init__(self) -> None:
        check_fields(self)
        _check_modalities("pretrain.modalities", self.modalities, SCENE_MODALITIES)


@dataclass(frozen=True)
class FinetuneSettings:
    """The pick-success head, its inputs and its training."""

    modalities: tuple[str, ...] = ("rgb", "depth", "pick_location")
    variant: Literal["local", "global"] = "local"  # which rows of the crops table
    crop_size: Annotated[int, Range(16, 2048)] = 96  # the crops rows read (`pickeval features --crop-size`)
    padding_px: Annotated[int, Range(0, 1000)] = 50  # local rows: the padding they were cut with
    image_size: Annotated[int, Range(16, 1024)] = 96  # model input; crops are resized to it if different
    pick_image: Literal["square", "cups"] = "square"  # which pick-location rows (features pick_image_cups)
    stacked: bool = False  # all visual modalities as channels of one image (the paper's cheaper variant)
    pooling: Literal["cross_attention", "mean"] = "cross_attention"
    attention_heads: Annotated[int, Range(1, 64)] = 1
    pick_embed_dim: Annotated[int, Range(4, 4096)] = 64
    head_hidden: Annotated[int, Range(4, 8192)] = 128
    max_cups: Annotated[int, Range(1, 64)] = 16  # length of the activated-cups vector (cup_mask bits)
    encoder: Literal["finetune", "frozen"] = "finetune"
    init: Literal["pretrained", "random"] = "pretrained"  # "pretrained": in-domain or --init weights
    augment: bool = True
    # The data path as built for speed: augmentation reads the scene images a row group at a time
    # (the order shuffled by row group, then within), crops normalised in numpy. false: as before
    # (scattered scene reads, torch per crop), for `bench/deep_train_speed.py`'s comparison.
    fast_data: bool = True
    epochs: Annotated[int, Range(1, 10_000)] = 10
    max_steps: Annotated[int, Range(0, 10_000_000)] = 0  # 0: no cap beyond the epochs
    batch_size: Annotated[int, Range(1, 65_536)] = 32
    learning_rate: Annotated[float, Range(0, 1, min_open=True)] = 3e-4
    encoder_lr_scale: Annotated[float, Range(0, 10)] = 0.3  # the pretrained encoder moves slower
    weight_decay: Annotated[float, Range(0, 10)] = 0.05
    class_balance: Literal["pos_weight", "none"] = "pos_weight"
    patience: Annotated[int, Range(1, 10_000)] = 3  # epochs without a better validation AUC

    def __post_init__(self) -> None:
        check_fields(self)
        _check_modalities("finetune.modalities", self.modalities, VISUAL_MODALITIES)
        if self.variant == "global" and self.augment:
            msg = "finetune.augment = true needs finetune.variant = 'local' (the global view is not shifted)"
            raise ConfigError(msg)
        if "native" in self.modalities and self.crop_size != self.image_size:
            msg = (
                f"finetune.modalities has 'native', whose pixels are never resampled: set "
                f"finetune.image_size = finetune.crop_size ({self.crop_size}), not {self.image_size}"
            )
            raise ConfigError(msg)
        if "native" in self.modalities and self.stacked:
            msg = "finetune.stacked = true stacks one window's images: drop 'native' from finetune.modalities"
            raise ConfigError(msg)

    @property
    def scene_modalities(self) -> tuple[str, ...]:
        return tuple(m for m in self.modalities if m not in PICK_MODALITIES)


@dataclass(frozen=True)
class FusedSettings:
    """The fused model's expert features (``kind = "fused"``): the shallow model's inputs, checked
    against the same allow-list, into the head beside the encoder's pooled tokens."""

    features: tuple[str, ...] = FEATURE_NAMES  # the shallow model's default: every expert feature
    embed_dim: Annotated[int, Range(4, 4096)] = 64  # width of the expert features' MLP

    def __post_init__(self) -> None:
        check_fields(self)
        try:
            check_inputs("features", self.features)
        except ModelError as err:
            raise ConfigError(f"fused.features: {err}") from err
        if not self.features:
            msg = "fused.features is empty; list expert features (`pickeval features --list`)"
            raise ConfigError(msg)


@dataclass(frozen=True)
class DeepConfig:
    name: str = "deep"
    # "deep": pixels and the pick's geometry; "fused": the expert features too (`pickeval train fused`).
    kind: Literal["deep", "fused"] = "deep"
    seed: int = 0  # fixed, reported; never searched to make the model win
    encoder: EncoderSettings = field(default_factory=EncoderSettings)
    pretrain: PretrainSettings = field(default_factory=PretrainSettings)
    finetune: FinetuneSettings = field(default_factory=FinetuneSettings)
    fused: FusedSettings = field(default_factory=FusedSettings)
    device: Literal["auto", "cpu", "cuda", "mps"] = "auto"
    bf16: bool = True  # autocast on CUDA only
    compile: bool = True  # torch.compile on CUDA only
    workers: Annotated[int, Range(0, 64)] = 0  # DataLoader worker processes
    threads: Annotated[int, Range(0, 256)] = 0  # torch CPU threads; 0: torch's default
    checkpoint_every_s: Annotated[float, Range(0, 86_400)] = 120.0  # resumable state, at least this often

    def __post_init__(self) -> None:
        check_fields(self)
        for settings in (self.pretrain, self.finetune):
            if settings.image_size % self.encoder.patch_size:
                msg = (
                    f"image_size {settings.image_size} is not a multiple of encoder.patch_size "
                    f"{self.encoder.patch_size}"
                )
                raise ConfigError(msg)


def config_path(name: str) -> Path:
    """The shipped config ``name`` (`CONFIG_NAMES`)."""
    if name not in CONFIG_NAMES:
        msg = f"deep config {name!r}: not a file, nor one of the shipped configs ({', '.join(CONFIG_NAMES)})"
        raise ConfigError(msg)
    return Path(str(resources.files("pickeval.models.deep") / "configs" / f"{name}.toml"))


def load_deep_config(
    source: Path | str | DeepConfig | None = None,
    *,
    overrides: Mapping[str, object] | None = None,
    overrides_origin: str = "overrides",
) -> DeepConfig:
    """A config from a shipped name (``cpu-small``), a TOML path, an instance or the defaults."""
    if isinstance(source, str) and not Path(source).is_file():
        source = config_path(source)
    return load_config(
        DeepConfig,
        source or DeepConfig(),
        overrides=overrides,
        overrides_origin=overrides_origin,
        table="deep",
    )
