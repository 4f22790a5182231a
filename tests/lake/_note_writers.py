"""Writers of one lake on S3, each a process of its own, for the takeover tests (`test_s3_takeover`).

    python -m tests.lake._note_writers stall LAKE STEP LEASE_S ID
    python -m tests.lake._note_writers write LAKE GO_FILE READY_FILE ID

``stall``: a transaction with a lease of ``LEASE_S`` that stops itself (SIGSTOP: alive, as a writer on
another machine that hangs or lost its network) at ``STEP``: ``before-commit`` (its note claimed,
nothing committed) or ``after-first-table`` (one table committed, the manifest not). Resumed
(SIGCONT), it goes on and prints what came of it.
``write``: writes its file, says it is ready, waits for ``GO_FILE`` (so that every writer reaches the
lake in the same millisecond), commits it in one transaction and prints what the transaction did.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import pyarrow as pa

from pickeval.errors import LakeLockedError
from pickeval.lake import transaction as tx_module
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.lake.transaction import transaction
from pickeval.schemas.lake import with_format_version

SCHEMA = with_format_version(pa.schema([pa.field("pick_id", pa.string()), pa.field("score", pa.float64())]))
PARTITION = Path("cell_id=c1") / "date=2026-03-02"


def data_file(lake: Path, table: str, name: str) -> Path:
    """A new file of ``table`` holding the one row ``name``."""
    path = lake / table / PARTITION / f"{name}.parquet"
    write_atomic(pa.table({"pick_id": [name], "score": [0.5]}, schema=SCHEMA), path, WriteLayout())
    return path


def _stop_at(step: str) -> None:
    owner: Any = tx_module.Transaction
    name = {"before-commit": "commit", "after-first-table": "_commit_table"}[step]
    original = getattr(owner, name)

    def stopped(self: Any, *args: Any, **kwargs: Any) -> Any:
        if step == "before-commit":
            os.kill(os.getpid(), signal.SIGSTOP)
            return original(self, *args, **kwargs)
        made = original(self, *args, **kwargs)
        os.kill(os.getpid(), signal.SIGSTOP)
        return made

    setattr(owner, name, stopped)


def stall(lake: Path, step: str, lease_s: float, ident: str) -> None:
    files = {table: data_file(lake, table, f"{ident}-{table}") for table in ("picks", "scenes")}
    _stop_at(step)
    try:
        with transaction(lake, app_id=f"stalled {ident}", lease_s=lease_s) as tx:
            for table, path in files.items():
                tx.add(table, [path])
            tx.manifest.record(ManifestEntry(ident, f"/logs/{ident}", 1, "mcap", "ok"))
    except LakeLockedError as err:
        print(json.dumps({"error": str(err)}))
        return
    print(json.dumps({"version": tx.version}))


def write(lake: Path, go: Path, ready: Path, ident: str) -> None:
    path = data_file(lake, "picks", ident)
    ready.touch()
    while not go.exists():
        time.sleep(0.001)
    started = time.time()
    with transaction(lake, app_id=f"writer {ident}") as tx:
        tx.add("picks", [path])
        tx.manifest.record(ManifestEntry(ident, f"/logs/{ident}", 1, "mcap", "ok"))
    print(json.dumps({"took_over": tx.took_over, "version": tx.version, "started": started}))


def main(argv: list[str]) -> None:
    command, lake, *rest = argv
    if command == "stall":
        stall(Path(lake), rest[0], float(rest[1]), rest[2])
    else:
        write(Path(lake), Path(rest[0]), Path(rest[1]), rest[2])


if __name__ == "__main__":
    main(sys.argv[1:])
