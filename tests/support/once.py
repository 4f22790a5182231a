"""What the suite builds once per test run, however many processes run it.

Under pytest-xdist (``make test`` runs ``pytest -n auto``) each worker is its own process with its own
session fixtures, so a lake that a session fixture builds would be built once per worker. `shared`
makes it once per run: the first worker to ask builds it while holding a file lock in the run's
folder (the base temp folder all the workers' folders sit in), and pickles what it built there (a
path, usually, to a folder below that worker's temp folder); a worker that asks later waits for the
lock and reads it. Without xdist the run's folder is the session's own base temp folder.

What is built is shared read-only: a test that changes a lake works on a copy (``lake_copy``).
"""

from __future__ import annotations

import os
import pickle
from typing import TYPE_CHECKING, TypeVar, cast

from filelock import FileLock

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    import pytest

T = TypeVar("T")

_BUILT: dict[str, object] = {}
_RUN_FOLDER: list[Path] = []  # set once a session starts (`use_run_folder`); empty: this process only


def run_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder of this test run that every worker sees: the parent of a worker's base temp folder
    (xdist gives each worker a folder below the controller's), else the session's base temp folder."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def use_run_folder(folder: Path) -> None:
    """From now on, `shared` builds are found by every process through ``folder``."""
    _RUN_FOLDER[:] = [folder / "built-once"]
    _RUN_FOLDER[0].mkdir(exist_ok=True)


def shared(key: str, make: Callable[[], T]) -> T:
    """``make()``, called once per test run, whichever test module (and worker) asks first.

    Fixtures imported into several modules, or run by several workers, would otherwise build one
    lake each. ``make``'s result must pickle and, when it names files, they must outlive the
    session of the worker that made them (a ``tmp_path_factory`` folder does).
    """
    if key not in _BUILT:
        _BUILT[key] = _made_once(key, make) if _RUN_FOLDER else make()
    return cast("T", _BUILT[key])


def _made_once(key: str, make: Callable[[], T]) -> T:
    folder = _RUN_FOLDER[0]
    done = folder / f"{key}.pickle"
    with FileLock(folder / f"{key}.lock"):
        if done.is_file():
            return cast("T", pickle.loads(done.read_bytes()))
        value = make()
        done.write_bytes(pickle.dumps(value))
        return value
