"""Model cards: what a model is (kind, config, checkpoint hash, training data, feature and crop set
versions), read from the checkpoint's metadata file only, never from its weights."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from pickeval.models.builtin import BUILTIN_MODELS
from pickeval.models.checkpoint import read_checkpoint
from pickeval.reports.content import Section, Table
from pickeval.reports.numbers import num

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = ["ModelCard", "card_section", "model_card"]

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


def _value(value: float) -> str:
    """A validation figure: counts as integers, the rest with four digits."""
    return str(round(value)) if float(value).is_integer() else num(value, 4)


def card_section(cards: Sequence[ModelCard], names: dict[str, str], fingerprint: str) -> Section:
    """One table of facts per model, and its training config in full."""
    tables, blocks = [], []
    for card in cards:
        facts = [("kind", card.kind), ("model id (checkpoint content hash)", card.model_id)]
        if card.description:
            facts.append(("what it is", card.description))
        if card.path:
            trained_here = "yes" if card.training_fingerprint == fingerprint else "no (other or older data)"
            facts += [
                ("checkpoint", card.path),
                ("trained on split", card.split),
                ("training data fingerprint", card.training_fingerprint[:16]),
                ("trained on this lake's data as it is now", trained_here),
                ("feature set version", _version(card.feature_set_version)),
                ("crop set version", _version(card.crop_set_version)),
                ("pickeval version", card.pickeval_version),
            ]
            facts += [(f"validation {k}", _value(v)) for k, v in sorted(card.validation.items())]
        title = f"Model card: {names[card.model_id]}"
        tables.append(Table(title, ("field", "value"), tuple(facts), numeric=False))
        if card.config:
            blocks.append((f"{names[card.model_id]} config", card.config.strip()))
    return Section("Model cards", tables=tuple(tables), blocks=tuple(blocks))


def _version(value: int | None) -> str:
    return "none (the model reads no crops)" if value is None else str(value)
