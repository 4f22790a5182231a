"""Model cards: what a model is (kind, config, checkpoint hash, training data, feature and crop set
versions), read from the checkpoint's metadata file only, never from its weights."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pickeval.models.builtin import BUILTIN_MODELS
from pickeval.models.checkpoint import read_checkpoint

__all__ = ["ModelCard", "model_card"]

_BUILTIN_TEXT = {
    "picker": "the engineered picker's own score (the cell's deployed ranking; not a probability)",
    "oracle": "the synthetic cell's own success probability: a ceiling, unavailable on a real cell",
}


@dataclass(frozen=True)
class ModelCard:
    model_id: str
    name: str
    kind: str
    path: str = ""
    description: str = ""
    split: str = ""
    training_fingerprint: str = ""
    feature_set_version: int | None = None
    crop_set_version: int | None = None
    pickeval_version: str = ""
    config: str = ""
    validation: dict[str, float] = field(default_factory=dict)


def model_card(ref: str | Path) -> ModelCard:
    """The card of a built-in (by name) or of a checkpoint folder (`ModelError` if it is damaged)."""
    if isinstance(ref, str) and ref in BUILTIN_MODELS:
        info = BUILTIN_MODELS[ref].info
        return ModelCard(info.model_id, info.name, info.kind, description=_BUILTIN_TEXT.get(ref, "built-in"))
    meta = read_checkpoint(ref)
    return ModelCard(
        model_id=meta.content_hash,
        name=meta.name,
        kind=meta.kind,
        path=str(Path(ref)),
        split=meta.split,
        training_fingerprint=meta.training_fingerprint,
        feature_set_version=meta.feature_set_version,
        crop_set_version=meta.crop_set_version,
        pickeval_version=meta.pickeval_version,
        config=meta.config_toml,
        validation=dict(meta.validation),
    )
