"""What could not be ingested, and why: records of the ``quarantine`` table.

Nothing read from a log is dropped silently. A message that cannot be placed in the lake (an attempt
whose scene is not in the log, a second copy of a message, an image of the wrong size) becomes one
quarantine row naming the source, the topic, the stamp or byte offset, a kind and a reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

# Kinds of quarantine rows; the reason column says the details.
ORPHAN_ATTEMPT = "orphan_attempt"  # an attempt whose scene_stamp matches no scene of the source
ORPHAN_OUTCOME = "orphan_outcome"  # an outcome whose attempt_id matches no attempt
MISSING_OUTCOME = "missing_outcome"  # an attempt that never got an outcome
ORPHAN_SIM_TRUTH = "orphan_sim_truth"  # hidden physics of an attempt that did not become a pick
ORPHAN_CANDIDATE_TRUTH = "orphan_candidate_truth"  # per-candidate truth of no scene (or candidate) here
DUPLICATE = "duplicate"  # a second message for the same capture and role, attempt or outcome
DUPLICATE_SCENE = "duplicate_scene"  # a scene (cell, stamp) already ingested from another source
DUPLICATE_PICK = "duplicate_pick"  # a pick (cell, attempt) already ingested from another source
LATE_MESSAGE = "late_message"  # a scene message that arrived after its capture was written
BAD_IMAGE = "bad_image"  # wrong size or encoding, or undecodable image data
BAD_MESSAGE = "bad_message"  # a message whose fields could not be read
BAD_OUTCOME = "bad_outcome"  # an outcome code outside the known codes
WRONG_TYPE = "wrong_type"  # a contract topic with another message type than the topic map expects
CELL_MISMATCH = "cell_mismatch"  # a message of another cell than the source's
UNREADABLE_FILE = "unreadable_file"  # a file of the source that could not be opened or read on
# Reader losses keep the reader's own kinds: truncated, unreadable_chunk, undecodable, count_mismatch, ...

DATA_KINDS = frozenset(
    {
        ORPHAN_ATTEMPT, ORPHAN_OUTCOME, MISSING_OUTCOME, ORPHAN_SIM_TRUTH, ORPHAN_CANDIDATE_TRUTH, DUPLICATE,
        DUPLICATE_SCENE, DUPLICATE_PICK, LATE_MESSAGE, BAD_IMAGE, BAD_MESSAGE, BAD_OUTCOME, WRONG_TYPE,
        CELL_MISMATCH,
    }
)  # fmt: skip
"""Kinds that come from the data itself; any other kind is a damaged log (the source is ``partial``)."""

UNKNOWN_CELL = "unknown"
UNKNOWN_DATE = "unknown"


@dataclass(frozen=True)
class QuarantineRecord:
    """One message, or one span of a log, that did not make it into the lake."""

    kind: str
    reason: str
    topic: str | None = None
    stamp_ns: int | None = None
    offset: int | None = None


def utc_date(stamp_ns: int) -> str:
    """The hive ``date`` partition of a stamp: its UTC calendar date, ``YYYY-MM-DD``."""
    return datetime.fromtimestamp(stamp_ns / 1e9, tz=UTC).strftime("%Y-%m-%d")


def quarantine_row(
    record: QuarantineRecord,
    *,
    source_id: str,
    source_path: str,
    cell_id: str | None,
    fallback_date: str | None,
) -> dict[str, Any]:
    """The ``quarantine`` row of ``record``; dated by its stamp, else by the source's first stamp."""
    date = utc_date(record.stamp_ns) if record.stamp_ns is not None else fallback_date
    return {
        "source_id": source_id,
        "source_path": source_path,
        "topic": record.topic,
        "stamp_ns": record.stamp_ns,
        "offset": record.offset,
        "kind": record.kind,
        "reason": record.reason,
        "cell_id": cell_id or UNKNOWN_CELL,
        "date": date or UNKNOWN_DATE,
    }
