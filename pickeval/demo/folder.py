"""The demo's working folder: a new or empty folder, or one an earlier demo of the same size wrote.

The demo owns its ``--out`` folder: it replaces ``logs/`` there with freshly simulated logs and
retrains ``models/``. So it refuses, before any work, a folder that holds anything else (a user's
own ``logs/`` would be deleted), one that a demo of another size wrote (its lake holds other scenes
under the same source names), and one whose lake is of another format (`pickeval lake migrate`).
What it checks is recorded in ``pickeval-demo.json`` (`MARKER`), written before the first step.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from pickeval.errors import ConfigError
from pickeval.lake import Lake
from pickeval.lake.store import is_lake

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.demo.plan import DemoPlan

__all__ = ["DEMO_ENTRIES", "MARKER", "MARKER_FORMAT_VERSION", "claim_folder"]

MARKER = "pickeval-demo.json"
MARKER_FORMAT_VERSION = 1
DEMO_ENTRIES = frozenset({MARKER, "logs", "lake", "models", "report.html", "report.md"})
"""Everything a demo writes at the top of its folder: a folder of these only is an earlier demo's."""


def _size(plan: DemoPlan) -> dict[str, Any]:
    return {"scenes": plan.scenes, "cells": plan.cells, "quick": plan.quick}


def _recorded(marker: Path) -> dict[str, Any]:
    try:
        found = json.loads(marker.read_text())
    except (OSError, ValueError) as err:
        msg = f"{marker}: not a demo record ({err}); remove it, or give another --out"
        raise ConfigError(msg) from err
    if not isinstance(found, dict) or found.get("format_version") != MARKER_FORMAT_VERSION:
        version = found.get("format_version") if isinstance(found, dict) else None
        msg = (
            f"{marker}: format_version {version!r}, this pickeval writes {MARKER_FORMAT_VERSION}; "
            "remove the folder (the demo rebuilds it), or give another --out"
        )
        raise ConfigError(msg)
    return found


def claim_folder(out: Path, plan: DemoPlan) -> None:
    """Refuse ``out`` unless the demo of ``plan`` may work in it (see the module docstring); then
    record ``plan``'s size in it."""
    if out.exists() and not out.is_dir():
        msg = f"--out {out}: not a folder; give a new or empty folder"
        raise ConfigError(msg)
    entries = {p.name for p in out.iterdir()} if out.exists() else set()
    foreign = sorted(entries - DEMO_ENTRIES)
    if foreign:
        msg = (
            f"--out {out}: not empty and not a demo's folder (it holds {', '.join(foreign[:3])}"
            f"{', ...' if len(foreign) > 3 else ''}); the demo replaces logs/ there: give a new or "
            "empty folder"
        )
        raise ConfigError(msg)
    marker = out / MARKER
    size = _size(plan)
    if marker.exists():
        found = _recorded(marker)
        was = {key: found.get(key) for key in size}
        if was != size:
            msg = (
                f"--out {out}: a demo of {was['cells']} cells x {was['scenes']} scenes wrote it, this "
                f"one plans {size['cells']} x {size['scenes']}; give another --out, or remove this one"
            )
            raise ConfigError(msg)
    elif entries:
        msg = (
            f"--out {out}: holds {', '.join(sorted(entries))} but no {MARKER} (a demo of an older "
            "pickeval, or not a demo's); remove it, or give another --out"
        )
        raise ConfigError(msg)
    if is_lake(out / "lake"):
        Lake(out / "lake").snapshot()  # a lake of another format is refused here, with how to migrate
    out.mkdir(parents=True, exist_ok=True)
    marker.write_text(json.dumps({"format_version": MARKER_FORMAT_VERSION, **size}, indent=2) + "\n")
