"""Which picks a model learned from: the picks it was fitted on and the ones it was early-stopped on.

A checkpoint stores them in ``training-picks.parquet`` (``pick_id``, ``role`` = train or validation,
``format_version``); the file is one of the checkpoint's hashed files, so changing it after training
makes `read_checkpoint` refuse the checkpoint. An evaluation compares them with the picks it scores
(`pickeval.evaluate.overlap`): a model scored on picks it learned from looks better than it is.

Checkpoints written before pickeval recorded them have no such file: their training picks are
*unknown* (`TrainingPicks.known` is False), which an evaluation says loudly instead of failing. The
built-in models (picker, oracle) learned from no picks at all.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.parquet as pq

from pickeval.errors import ModelError

if TYPE_CHECKING:
    from collections.abc import Iterable

__all__ = [
    "TRAINING_PICKS_FILE",
    "TRAINING_PICKS_FORMAT_VERSION",
    "TrainingPicks",
    "read_training_picks",
    "training_picks_of",
    "write_training_picks",
]

TRAINING_PICKS_FILE = "training-picks.parquet"
TRAINING_PICKS_FORMAT_VERSION = 1
"""Bumped whenever the columns of ``training-picks.parquet`` change incompatibly."""

_SCHEMA = pa.schema(
    [
        pa.field("pick_id", pa.string(), nullable=False),
        pa.field("role", pa.string(), nullable=False),  # train (fitted) or validation (early stopping)
        pa.field("format_version", pa.int32(), nullable=False),
    ]
)
_ROLES = ("train", "validation")


@dataclass(frozen=True)
class TrainingPicks:
    """The picks a model was fitted on (``train``) and early-stopped on (``validation``).

    ``known`` is False for a checkpoint that did not record them: then both sets are empty and say
    nothing about overlap."""

    train: frozenset[str] = frozenset()
    validation: frozenset[str] = frozenset()
    known: bool = True

    @classmethod
    def of(cls, train: Iterable[str], validation: Iterable[str]) -> TrainingPicks:
        return cls(frozenset(map(str, train)), frozenset(map(str, validation)))

    @classmethod
    def unknown(cls) -> TrainingPicks:
        return cls(known=False)

    @property
    def all(self) -> frozenset[str]:
        return self.train | self.validation


def write_training_picks(folder: Path, picks: TrainingPicks) -> str:
    """Write ``training-picks.parquet`` into checkpoint folder ``folder``; returns its file name (to be
    hashed with the weight files)."""
    if not picks.known:
        msg = f"{folder}: a new checkpoint needs its training picks; pass the picks it was fitted on"
        raise ModelError(msg)
    ids = [*sorted(picks.train), *sorted(picks.validation)]
    roles = ["train"] * len(picks.train) + ["validation"] * len(picks.validation)
    table = pa.table(
        {
            "pick_id": pa.array(ids, pa.string()),
            "role": pa.array(roles, pa.string()),
            "format_version": pa.array([TRAINING_PICKS_FORMAT_VERSION] * len(ids), pa.int32()),
        },
        schema=_SCHEMA,
    )
    try:
        pq.write_table(table, folder / TRAINING_PICKS_FILE, compression="zstd")
    except OSError as err:
        msg = f"{folder / TRAINING_PICKS_FILE}: cannot be written ({err}); free space or pick another --out"
        raise ModelError(msg) from err
    return TRAINING_PICKS_FILE


def read_training_picks(folder: Path | str, files: Iterable[str]) -> TrainingPicks:
    """The training picks of checkpoint ``folder`` whose hashed files are ``files`` (its
    `CheckpointMeta.files`, already checked by `read_checkpoint`); unknown when it recorded none."""
    if TRAINING_PICKS_FILE not in set(files):
        return TrainingPicks.unknown()
    path = Path(folder) / TRAINING_PICKS_FILE
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as err:
        msg = f"{path}: cannot be read as Parquet ({err}); the checkpoint is damaged, retrain it"
        raise ModelError(msg) from err
    missing = [c for c in _SCHEMA.names if c not in table.column_names]
    if missing:
        msg = f"{path}: column(s) {', '.join(missing)} missing; the checkpoint is damaged, retrain it"
        raise ModelError(msg)
    versions = set(table.column("format_version").to_pylist())
    if versions - {TRAINING_PICKS_FORMAT_VERSION}:
        msg = (
            f"{path}: format_version {sorted(versions)}, this pickeval reads "
            f"{TRAINING_PICKS_FORMAT_VERSION}; load the checkpoint with the pickeval release that wrote it "
            "or retrain it with this one"
        )
        raise ModelError(msg)
    by_role: dict[str, set[str]] = {role: set() for role in _ROLES}
    for pick_id, role in zip(
        table.column("pick_id").to_pylist(), table.column("role").to_pylist(), strict=True
    ):
        if role not in by_role:
            msg = (
                f"{path}: role {role!r}, expected train or validation; the checkpoint is damaged, retrain it"
            )
            raise ModelError(msg)
        by_role[role].add(str(pick_id))
    return TrainingPicks.of(by_role["train"], by_role["validation"])


def training_picks_of(model: object) -> TrainingPicks:
    """The training picks of a loaded model: those it carries (``training_picks``), none for a model
    that declares it learned from no picks (the built-ins), unknown otherwise."""
    picks = getattr(model, "training_picks", None)
    if isinstance(picks, TrainingPicks):
        return picks
    return TrainingPicks.unknown()
