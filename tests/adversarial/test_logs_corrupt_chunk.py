"""Threat: one chunk of an MCAP file holds damaged compressed bytes (a bad disk block, a torn copy).

Guaranteed: that chunk alone is skipped. It is recorded as one ``unreadable_chunk`` ReadLoss with the
chunk's byte offset and the number of messages it held (from the file's index); every message of the
other chunks is read and decoded; no decompressor error escapes. This holds with the file's summary
(the chunk index drives the read) and without one (the records are walked).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.logs.reader import open_log
from tests.logs.hostile import mcap_chunks, write_chunked_mcap
from tests.support.logs import ATTEMPT

if TYPE_CHECKING:
    from pathlib import Path


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
@pytest.mark.parametrize("summary", [True, False])
def test_one_corrupt_chunk_loses_only_its_own_messages(
    tmp_path: Path, compression: str, summary: bool
) -> None:
    log = write_chunked_mcap(tmp_path / "cell.mcap", compression=compression)
    chunks = mcap_chunks(log.path)
    assert len(chunks) >= 16
    bad = chunks[len(chunks) // 2]
    data = bytearray(log.path.read_bytes())
    middle = bad.data_at + bad.data_length // 2
    data[middle : middle + 24] = b"\xa5" * 24
    if not summary:
        data = data[:-1]  # the end magic is gone: no summary, the records are walked
    log.path.write_bytes(bytes(data))
    lost_times = [t for t in log.times[ATTEMPT] if bad.start_ns <= t <= bad.end_ns]
    assert lost_times

    with open_log(log.path) as src:
        messages = list(src.messages())
        losses = list(src.losses)

    (loss,) = [loss for loss in losses if loss.kind == "unreadable_chunk"]
    assert loss.offset == bad.offset
    assert loss.messages_lost == len(lost_times)
    assert f"chunk at byte {bad.offset}" in loss.reason
    kept = [i for i, t in enumerate(log.times[ATTEMPT]) if t not in lost_times]
    assert [m.message.attempt_id for m in messages] == kept
