"""Hostile checkpoints built from a real one: copied into the test's folder, then changed and, where
a test wants the tamper check to pass, hashed again with the project's own writer."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from pickeval.models.checkpoint import METADATA_FILE, read_checkpoint, write_checkpoint

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path


def placed(checkpoint: Path, at: Path) -> Path:
    """A copy of ``checkpoint`` at ``at``."""
    shutil.copytree(checkpoint, at)
    return at


def rehashed(
    folder: Path,
    files: list[str] | None = None,
    *,
    edit: Callable[[Path], object] | None = None,
    **changes: Any,
) -> Path:
    """``folder`` (a sound checkpoint) after ``edit(folder)``, with its metadata rewritten (fields
    ``changes``) and every file of ``files`` (default: those it lists) hashed as it now is, so the
    content hash check passes."""
    meta = read_checkpoint(folder)
    if edit is not None:
        edit(folder)
    names = list(meta.files) if files is None else files
    (folder / METADATA_FILE).unlink()
    write_checkpoint(folder, replace(meta, **changes), names)
    return folder


def edit_model_json(folder: Path, change: Callable[[list[dict[str, Any]]], None]) -> Path:
    """``folder`` with ``change`` applied to the trees of its XGBoost ``model.json``, hashed again."""
    path = folder / "model.json"
    model = json.loads(path.read_text())
    change(model["learner"]["gradient_booster"]["model"]["trees"])
    return rehashed(folder, edit=lambda _: path.write_text(json.dumps(model)))
