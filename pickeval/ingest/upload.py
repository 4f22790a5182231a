"""A worker's part files, uploaded straight to a lake on S3 under write-once names (no rename there).

On S3 the worker that read a source (a Ray task on any node, or a local worker) uploads the part files
it staged on its own disk to their final keys, `pickeval.lake.transaction.write_once` names beside
``<table>/cell_id=<cell>/date=<day>/part-<source_id>.parquet``, and returns what the driver's add
actions need (`UploadedFile`: path, size, rows). The driver commits them in one lake transaction; a
run killed before that leaves objects that no Delta log lists, which no reader sees and ``pickeval
lake vacuum`` deletes. No local path is shared between the worker and the driver.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import replace
from typing import TYPE_CHECKING

import pyarrow.parquet as pq

from pickeval.ingest.results import UploadedFile
from pickeval.lake.layout import staged
from pickeval.lake.transaction import upload_new_file

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.ingest.results import SourceResult

__all__ = ["upload_parts"]


def upload_parts(result: SourceResult, lake: Path) -> SourceResult:
    """``result`` with its staged files uploaded to ``lake`` (`UploadedFile`, in ``files``' order)
    and its local staging folder removed."""
    if result.staging is None or not result.files:
        return result
    uploaded = []
    for relative in result.files:
        local = staged(result.staging, relative)
        target = upload_new_file(local, lake / relative)
        rows = pq.read_metadata(local).num_rows
        now_ms = time.time_ns() // 1_000_000
        uploaded.append(UploadedFile(relative, target, local.stat().st_size, rows, now_ms))
    shutil.rmtree(result.staging, ignore_errors=True)
    return replace(result, staging=None, uploaded=tuple(uploaded))
