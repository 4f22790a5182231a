"""The cell's per-candidate truth (``CandidateTruth`` messages) -> rows of ``candidate_truth``.

A message names the capture stamp of its scene (``scene_stamp``) and carries, per candidate, the
probability of success and of each failure code (an empty array: the cell does not give that code; a
NaN: not for that candidate). Like attempts, messages wait until every scene of the source is known
(:meth:`CandidateTruthLinker.link`); one whose scene is not in the source, or that names candidates
its scene did not log, is quarantined as ``orphan_candidate_truth``, a second one for a scene as
``duplicate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from pickeval.errors import DecodeError
from pickeval.ingest import decode
from pickeval.ingest import quarantine as q
from pickeval.ingest.picks import scene_near
from pickeval.schemas.lake import CANDIDATE_TRUTH_CODES

if TYPE_CHECKING:
    from collections.abc import Callable

    from pickeval.ingest.picks import Message, SceneKey

PROBABILITY_COLUMNS: tuple[str, ...] = ("p_success", *(f"p_{code}" for code in CANDIDATE_TRUTH_CODES))
"""The probability columns of ``candidate_truth``, named as the message's fields."""


@dataclass
class _Pending:
    scene_stamp_ns: int
    topic: str
    stamp_ns: int
    offset: int | None
    rows: list[dict[str, Any]]


def truth_rows(message: Any) -> list[dict[str, Any]]:
    """One row per candidate of a ``CandidateTruth`` (without its scene's keys); `DecodeError` when its
    arrays disagree in length or hold a probability outside [0, 1]."""
    index = decode.int_list(decode.field(message, "candidate_index"))
    columns: dict[str, list[float | None]] = {}
    for name in PROBABILITY_COLUMNS:
        values = np.asarray(decode.field(message, name), dtype=np.float64).reshape(-1)
        if values.size == 0:
            columns[name] = [None] * len(index)  # the cell does not give this code
            continue
        if values.size != len(index):
            msg = f"CandidateTruth.{name} holds {values.size} values for {len(index)} candidates"
            raise DecodeError(msg)
        finite = values[np.isfinite(values)]
        if finite.size and not (finite.min() >= 0.0 and finite.max() <= 1.0 + 1e-6):
            msg = f"CandidateTruth.{name} holds a value outside [0, 1]: a probability is meant"
            raise DecodeError(msg)
        columns[name] = [float(v) if math.isfinite(v) else None for v in values]
    return [
        {"candidate_index": k, **{name: columns[name][i] for name in PROBABILITY_COLUMNS}}
        for i, k in enumerate(index)
    ]


@dataclass(kw_only=True)
class CandidateTruthLinker:
    """Collects the ``CandidateTruth`` messages of one source and links them to its scenes.

    ``accept(message, item)`` is the scene assembler's cell check; rows go to ``emit(table, row)``,
    quarantine records to ``quarantine(record)``.
    """

    cell_id: str
    tolerance_ns: int
    accept: Callable[[Any, Message], bool]
    emit: Callable[[str, dict[str, Any]], None]
    quarantine: Callable[[q.QuarantineRecord], None]
    _pending: list[_Pending] = field(default_factory=list, init=False)

    def add(self, item: Message) -> None:
        message = item.message
        rows = truth_rows(message)
        if self.accept(message, item):
            scene_stamp = decode.stamp_ns(decode.field(message, "scene_stamp"))
            stamp = decode.header_stamp_ns(message)
            self._pending.append(_Pending(scene_stamp, item.topic, stamp, item.offset, rows))

    def link(self, scenes: list[SceneKey]) -> None:
        """Emit the rows of every message whose scene is in the source; quarantine the rest."""
        scenes = sorted(scenes, key=lambda s: s.stamp_ns)
        stamps = [s.stamp_ns for s in scenes]
        linked: dict[str, _Pending] = {}
        for pending in self._pending:
            scene = scene_near(pending.scene_stamp_ns, scenes, stamps, tolerance_ns=self.tolerance_ns)
            if scene is None:
                reason = (
                    f"candidate truth of capture stamp {pending.scene_stamp_ns}: no such scene in this source"
                )
                self._record(q.ORPHAN_CANDIDATE_TRUTH, reason, pending)
                continue
            if scene.scene_id in linked:
                first = linked[scene.scene_id].offset
                reason = f"second candidate truth for scene {scene.scene_id} (first at offset {first})"
                self._record(q.DUPLICATE, reason, pending)
                continue
            count = scene.candidate_count or 0
            unknown = [r["candidate_index"] for r in pending.rows if not 0 <= r["candidate_index"] < count]
            if unknown:
                reason = (
                    f"candidate truth of scene {scene.scene_id} names candidate {unknown[0]}, "
                    f"and the scene logged {count} candidates"
                )
                self._record(q.ORPHAN_CANDIDATE_TRUTH, reason, pending)
                continue
            linked[scene.scene_id] = pending
            part = {"scene_id": scene.scene_id, "cell_id": self.cell_id, "date": scene.date}
            for row in pending.rows:
                self.emit("candidate_truth", {**part, **row})

    def _record(self, kind: str, reason: str, pending: _Pending) -> None:
        self.quarantine(q.QuarantineRecord(kind, reason, pending.topic, pending.stamp_ns, pending.offset))
