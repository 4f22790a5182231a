"""The deep multimodal model: a MultiMAE encoder (RGB, depth, semantics, pick-location image),
pretrained in-domain by masked multimodal reconstruction, finetuned with a pick-success head.

Needs the optional extra ``pickeval[deep]`` (torch, safetensors): nothing outside this package imports
torch, so the rest of pickeval works without it.

>>> config = EncoderConfig(dim=192, depth=4, heads=3, image_size=96)
>>> encoder = MultiViT(config)  # or load_multimae("multimae-b.pth", EncoderConfig.vit_base())
>>> tokens = encoder({"rgb": rgb, "depth": depth})  # (B, 2 * 36 + 1, 192): rgb, depth, global token
>>> model = MultiMAEPretrain(config)                # + masking and one decoder per modality
>>> loss, parts = model(batch, generator=generator)  # batch from ScenePretrainData

Training and using the pick-success model (`train_deep`, `DeepModel`; ablations: `pickeval.evaluate.ablate`):

>>> model = train_deep(lake, split="default", out="ckpt/deep", config="cpu-small")  # pretrain + finetune
>>> fused = train_fused(lake, split="default", out="ckpt/fused")  # + expert features (fused-cpu-small)
>>> predict(lake, "ckpt/deep")                      # pickeval.models.predict, as for any checkpoint
"""

from __future__ import annotations

try:
    import torch  # noqa: F401  (the whole package needs it; say so once, here)
except ImportError as err:
    msg = "the deep model needs torch and safetensors: pip install 'pickeval[deep]'"
    raise ImportError(msg) from err

from pickeval.models.deep.config import DeepConfig, load_deep_config
from pickeval.models.deep.encoder import (
    IMAGE_CHANNELS,
    MODALITIES,
    SEMSEG_CLASSES,
    EncoderConfig,
    Modality,
    MultiViT,
)
from pickeval.models.deep.masking import MaskPlan, sample_masks, visible_budget
from pickeval.models.deep.model import DeepModel
from pickeval.models.deep.normalise import normalise_rgb, standardise_depth
from pickeval.models.deep.pretrain import (
    PRETRAIN_MODALITIES,
    MultiMAEPretrain,
    PretrainConfig,
    Reconstruction,
    save_encoder,
)
from pickeval.models.deep.scenes import SceneCropConfig, ScenePretrainData
from pickeval.models.deep.train import pretrain_deep, train_deep, train_fused
from pickeval.models.deep.weights import load_multimae, read_state_dict

__all__ = [
    "IMAGE_CHANNELS",
    "MODALITIES",
    "PRETRAIN_MODALITIES",
    "SEMSEG_CLASSES",
    "DeepConfig",
    "DeepModel",
    "EncoderConfig",
    "MaskPlan",
    "Modality",
    "MultiMAEPretrain",
    "MultiViT",
    "PretrainConfig",
    "Reconstruction",
    "SceneCropConfig",
    "ScenePretrainData",
    "load_deep_config",
    "load_multimae",
    "normalise_rgb",
    "pretrain_deep",
    "read_state_dict",
    "sample_masks",
    "save_encoder",
    "standardise_depth",
    "train_deep",
    "train_fused",
    "visible_budget",
]
