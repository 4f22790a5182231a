"""The deep multimodal model: a MultiMAE encoder (RGB, depth, semantics, pick-location image),
pretrained in-domain by masked multimodal reconstruction, finetuned with a pick-success head.

Needs the optional extra ``pickeval[deep]`` (torch, safetensors): nothing outside this package imports
torch, so the rest of pickeval works without it.

>>> config = EncoderConfig(dim=192, depth=4, heads=3, image_size=96)
>>> encoder = MultiViT(config)  # or load_multimae("multimae-b.pth", EncoderConfig.vit_base())
>>> tokens = encoder({"rgb": rgb, "depth": depth})  # (B, 2 * 36 + 1, 192): rgb, depth, global token
"""

from __future__ import annotations

from pickeval.models.deep.encoder import (
    IMAGE_CHANNELS,
    MODALITIES,
    SEMSEG_CLASSES,
    EncoderConfig,
    Modality,
    MultiViT,
)
from pickeval.models.deep.weights import load_multimae, read_state_dict

__all__ = [
    "IMAGE_CHANNELS",
    "MODALITIES",
    "SEMSEG_CLASSES",
    "EncoderConfig",
    "Modality",
    "MultiViT",
    "load_multimae",
    "read_state_dict",
]
