"""Scene association: messages of one source -> rows of scenes, scene_images, segments, candidates, picks.

- The messages of one capture (colour, depth, instances, camera_info, segments, candidates) carry its
  capture stamp in ``header.stamp``; those within ``association_tolerance`` of the first one form a
  scene, whose stamp is the colour image's (else the earliest member's).
- An attempt links to the scene whose stamp is within the tolerance of its ``scene_stamp``, an outcome
  and the hidden physics (``sim_truth``) to the attempt with their ``attempt_id``.
- Everything that does not fit (orphans, duplicates, images of the wrong size or encoding, late
  messages) becomes a `QuarantineRecord`.

Captures are written as the log goes by: once the log time is ``flush_after_ns`` past a capture it is
complete, so a source's images never pile up in memory. Attempts, outcomes and truths are small and are
linked at :meth:`SceneAssembler.finish`, when every scene of the source is known.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from pickeval.ingest import decode
from pickeval.ingest import quarantine as q
from pickeval.ingest.topic_map import (
    ATTEMPT,
    CAMERA_INFO,
    CANDIDATES,
    COLOR,
    DEPTH,
    IMAGE_ROLES,
    INSTANCES,
    OUTCOME,
    SCENE_ROLES,
    SEGMENTS,
    SIM_TRUTH,
    TopicMap,
)
from pickeval.schemas.classes import SEMANTIC_CLASSES
from pickeval.schemas.images import AUTO, codecs_label, encode_image, scene_codecs
from pickeval.schemas.lake import pick_key, scene_key
from pickeval.schemas.outcomes import Outcome

if TYPE_CHECKING:
    from collections.abc import Callable

_COLUMN_OF_ROLE = {COLOR: "rgb", DEPTH: "depth", INSTANCES: "instances"}
DEFAULT_FLUSH_AFTER_NS = 5_000_000_000
"""A capture is complete once the log is this far past its stamp (log times lag by tens of ms)."""


class Message(Protocol):
    """What the assembler needs of a log message (the reader's ``LogMessage``)."""

    @property
    def topic(self) -> str: ...
    @property
    def log_time_ns(self) -> int: ...
    @property
    def message(self) -> Any: ...
    @property
    def offset(self) -> int | None: ...


@dataclass
class _Capture:
    anchor_ns: int
    stamps: dict[str, int] = field(default_factory=dict)
    offsets: dict[str, int | None] = field(default_factory=dict)
    blobs: dict[str, bytes] = field(default_factory=dict)
    sizes: dict[str, tuple[int, int]] = field(default_factory=dict)
    camera: dict[str, Any] | None = None
    segments: list[dict[str, Any]] | None = None
    candidates: list[dict[str, Any]] | None = None
    written: bool = False


@dataclass(frozen=True)
class _Scene:
    stamp_ns: int
    scene_id: str
    date: str


@dataclass
class _Linked:
    """An attempt, outcome or truth waiting for :meth:`SceneAssembler.finish`."""

    attempt_id: int
    topic: str
    stamp_ns: int
    offset: int | None
    values: dict[str, Any]


@dataclass
class AssemblySummary:
    """What one source produced: keys for cross-source de-duplication, counts, quarantine records."""

    scene_ids: list[str] = field(default_factory=list)
    pick_ids: list[str] = field(default_factory=list)
    rows: dict[str, int] = field(default_factory=dict)
    quarantined: list[q.QuarantineRecord] = field(default_factory=list)
    first_stamp_ns: int | None = None


class SceneAssembler:
    """Associates the contract messages of one source and hands finished rows to ``sink(table, row)``."""

    def __init__(
        self,
        topic_map: TopicMap,
        *,
        cell_id: str,
        source_id: str,
        sink: Callable[[str, dict[str, Any]], None],
        codec: str = AUTO,
        flush_after_ns: int = DEFAULT_FLUSH_AFTER_NS,
    ) -> None:
        self._map = topic_map
        self._cell_id = cell_id
        self._source_id = source_id
        self._sink = sink
        self._codecs = scene_codecs(codec)  # scene_images column -> blob codec
        self._codec_label = codecs_label(self._codecs)
        self._flush_after_ns = flush_after_ns
        self._tolerance = topic_map.association_tolerance_ns
        self._anchors: list[int] = []  # sorted anchor stamps of all captures seen
        self._captures: dict[int, _Capture] = {}
        self._open: deque[_Capture] = deque()  # in order of creation
        self._scenes: list[_Scene] = []  # sorted by stamp at finish
        self._last_camera: dict[str, Any] | None = None
        self._first_size: tuple[int, int] | None = None
        self._attempts: dict[int, _Linked] = {}
        self._outcomes: dict[int, _Linked] = {}
        self._truths: dict[int, _Linked] = {}
        self.summary = AssemblySummary()

    # --- intake -------------------------------------------------------------------------------------
    def add(self, role: str, item: Message) -> None:
        """Take one message of ``role``; messages must come in log-time order (as readers yield them)."""
        self._flush_older_than(item.log_time_ns - self._flush_after_ns)
        try:
            if role in SCENE_ROLES:
                self._add_scene_message(role, item)
            elif role == ATTEMPT:
                self._add_attempt(item)
            elif role == OUTCOME:
                self._add_linked(self._outcomes, item, self._outcome_values(item.message))
            elif role == SIM_TRUTH:
                self._add_linked(self._truths, item, self._truth_values(item.message))
        except decode.DecodeError as err:
            kind = q.BAD_IMAGE if role in IMAGE_ROLES else q.BAD_MESSAGE
            self._quarantine(kind, f"{role}: {err}", item)

    def _quarantine(self, kind: str, reason: str, item: Message, *, stamp_ns: int | None = None) -> None:
        stamp = stamp_ns if stamp_ns is not None else item.log_time_ns
        self.summary.quarantined.append(q.QuarantineRecord(kind, reason, item.topic, stamp, item.offset))

    def _check_cell(self, message: Any, item: Message) -> bool:
        cell = message.get("cell_id") if isinstance(message, dict) else getattr(message, "cell_id", None)
        if cell and self._map.cell_id is None and cell != self._cell_id:
            self._quarantine(q.CELL_MISMATCH, f"cell_id {cell!r} in a source of cell {self._cell_id!r}", item)
            return False
        return True

    def _capture_for(self, stamp: int) -> _Capture:
        i = bisect.bisect_left(self._anchors, stamp)
        best: int | None = None
        for j in (i - 1, i):
            if not 0 <= j < len(self._anchors):
                continue
            gap = abs(self._anchors[j] - stamp)
            if gap <= self._tolerance and (best is None or gap < abs(best - stamp)):
                best = self._anchors[j]
        if best is not None:
            return self._captures[best]
        capture = _Capture(anchor_ns=stamp)
        self._anchors.insert(i, stamp)
        self._captures[stamp] = capture
        self._open.append(capture)
        return capture

    def _add_scene_message(self, role: str, item: Message) -> None:
        message = item.message
        stamp = decode.header_stamp_ns(message)
        if role in (SEGMENTS, CANDIDATES) and not self._check_cell(message, item):
            return
        if self.summary.first_stamp_ns is None or stamp < self.summary.first_stamp_ns:
            self.summary.first_stamp_ns = stamp
        capture = self._capture_for(stamp)
        if role in capture.stamps:
            first = capture.offsets[role]
            where = f" (first at offset {first})" if first is not None else ""
            self._quarantine(
                q.DUPLICATE, f"second {role} message for capture stamp {stamp}{where}", item, stamp_ns=stamp
            )
            return
        if capture.written:
            reason = f"{role} for capture stamp {stamp} arrived after its scene was written"
            self._quarantine(q.LATE_MESSAGE, reason, item, stamp_ns=stamp)
            return
        if role in IMAGE_ROLES:
            binding = self._map.binding(role)
            assert binding is not None and binding.encoding is not None  # role_of() found it
            array = decode.decode_image(role, message, binding.encoding)
            capture.blobs[role] = encode_image(array, codec=self._codecs[_COLUMN_OF_ROLE[role]])
            capture.sizes[role] = (int(array.shape[1]), int(array.shape[0]))
        elif role == CAMERA_INFO:
            capture.camera = decode.intrinsics(message)
        elif role == SEGMENTS:
            capture.segments = [self._segment_values(s) for s in decode.field(message, "segments")]
        elif role == CANDIDATES:
            capture.candidates = [decode.candidate_values(c) for c in decode.field(message, "candidates")]
        capture.stamps[role] = stamp
        capture.offsets[role] = item.offset

    @staticmethod
    def _segment_values(segment: Any) -> dict[str, Any]:
        cls = int(decode.field(segment, "semantic_class"))
        return {
            "instance_id": int(decode.field(segment, "instance_id")),
            "semantic_class": cls,
            "class_name": SEMANTIC_CLASSES[cls] if 0 <= cls < len(SEMANTIC_CLASSES) else None,
            "confidence": float(decode.field(segment, "confidence")),
            "pixel_count": int(decode.field(segment, "pixel_count")),
        }

    def _add_attempt(self, item: Message) -> None:
        message = item.message
        if not self._check_cell(message, item):
            return
        values = {
            "scene_stamp_ns": decode.stamp_ns(decode.field(message, "scene_stamp")),
            "attempt_stamp": decode.header_stamp_ns(message),
            "policy": str(decode.field(message, "policy")),
            **decode.candidate_values(decode.field(message, "candidate")),
            "cup_x": decode.float_list(decode.field(message, "cup_x")),
            "cup_y": decode.float_list(decode.field(message, "cup_y")),
            "cup_radius": float(decode.field(message, "cup_radius")),
        }
        self._add_linked(self._attempts, item, values)

    @staticmethod
    def _outcome_values(message: Any) -> dict[str, Any]:
        return {
            "code": int(decode.field(message, "code")),
            "code_name": str(decode.field(message, "code_name")),
            "outcome_stamp": decode.header_stamp_ns(message),
            "lifted_instance_ids": decode.int_list(decode.field(message, "lifted_instance_ids")),
            "duration": float(decode.field(message, "duration")),
        }

    @staticmethod
    def _truth_values(message: Any) -> dict[str, Any]:
        return {
            "target_item": int(decode.field(message, "target_item")),
            "cup_seal": decode.float_list(decode.field(message, "cup_seal")),
            "cup_item": decode.int_list(decode.field(message, "cup_item")),
            "lift_force": float(decode.field(message, "lift_force")),
            "required_force": float(decode.field(message, "required_force")),
            "force_margin": float(decode.field(message, "force_margin")),
            "torque_margin": float(decode.field(message, "torque_margin")),
            "lifted_items": decode.int_list(decode.field(message, "lifted_items")),
            "p_success": float(decode.field(message, "p_success")),
            "code_name": str(decode.field(message, "code_name")),
        }

    def _add_linked(self, into: dict[int, _Linked], item: Message, values: dict[str, Any]) -> None:
        message = item.message
        if into is not self._attempts and not self._check_cell(message, item):
            return
        attempt_id = int(decode.field(message, "attempt_id"))
        stamp = decode.header_stamp_ns(message)
        if attempt_id in into:
            first = into[attempt_id]
            reason = f"second message for attempt {attempt_id} (first at offset {first.offset})"
            self._quarantine(q.DUPLICATE, reason, item, stamp_ns=stamp)
            return
        into[attempt_id] = _Linked(attempt_id, item.topic, stamp, item.offset, values)

    # --- captures -> scenes -------------------------------------------------------------------------
    def _flush_older_than(self, limit_ns: int) -> None:
        while self._open and self._open[0].anchor_ns < limit_ns:
            self._write_capture(self._open.popleft())

    def _expected_size(self, capture: _Capture) -> tuple[int, int] | None:
        if self._map.image_width is not None and self._map.image_height is not None:
            return (self._map.image_width, self._map.image_height)
        camera = capture.camera or self._last_camera
        if camera is not None:
            return (camera["width"], camera["height"])
        return self._first_size

    def _write_capture(self, capture: _Capture) -> None:
        capture.written = True
        if capture.camera is not None:
            self._last_camera = capture.camera
        if set(capture.stamps) <= {CAMERA_INFO}:
            return  # a lone (latched) camera_info only updates the intrinsics
        stamp = capture.stamps.get(COLOR, min(capture.stamps.values()))
        scene = _Scene(stamp, scene_key(self._cell_id, stamp), q.utc_date(stamp))
        if self._first_size is None and capture.sizes:
            self._first_size = next(iter(capture.sizes.values()))
        expected = self._expected_size(capture)
        for role, size in list(capture.sizes.items()):
            if expected is not None and size != expected:
                reason = (
                    f"{role} image is {size[0]}x{size[1]}, the scene's images are {expected[0]}x{expected[1]}"
                )
                self.summary.quarantined.append(
                    q.QuarantineRecord(
                        q.BAD_IMAGE, reason, self._topic(role), capture.stamps[role], capture.offsets[role]
                    )
                )
                del capture.blobs[role], capture.sizes[role]
        self._emit_scene(scene, capture, expected)
        capture.blobs.clear()  # the bytes are in the sink now
        self._scenes.append(scene)
        self.summary.scene_ids.append(scene.scene_id)

    def _topic(self, role: str) -> str | None:
        binding = self._map.binding(role)
        return binding.topic if binding else None

    def _emit_scene(self, scene: _Scene, capture: _Capture, size: tuple[int, int] | None) -> None:
        part = {"scene_id": scene.scene_id, "cell_id": self._cell_id, "date": scene.date}
        camera = capture.camera or self._last_camera or {}
        segments, candidates = capture.segments or [], capture.candidates or []
        width, height = size if size is not None else (camera.get("width"), camera.get("height"))
        self._emit(
            "scenes",
            {
                **part,
                "stamp": scene.stamp_ns,
                "stamp_ns": scene.stamp_ns,
                "source_id": self._source_id,
                "width": width,
                "height": height,
                **{k: camera.get(k) for k in ("fx", "fy", "cx", "cy")},
                "has_rgb": COLOR in capture.blobs,
                "has_depth": "depth" in capture.blobs,
                "has_instances": "instances" in capture.blobs,
                "segment_count": len(segments) if capture.segments is not None else None,
                "candidate_count": len(candidates) if capture.candidates is not None else None,
            },
        )
        if capture.blobs:
            self._emit(
                "scene_images",
                {
                    **part,
                    "codec": self._codec_label,
                    "width": width,
                    "height": height,
                    "rgb": capture.blobs.get(COLOR),
                    "depth": capture.blobs.get("depth"),
                    "instances": capture.blobs.get("instances"),
                },
            )
        for row in segments:
            self._emit("segments", {**part, **row})
        for row in candidates:
            self._emit("candidates", {**part, **row})

    def _emit(self, table: str, row: dict[str, Any]) -> None:
        self._sink(table, row)
        self.summary.rows[table] = self.summary.rows.get(table, 0) + 1

    # --- attempts -> picks --------------------------------------------------------------------------
    def _scene_near(self, stamp: int, stamps: list[int]) -> _Scene | None:
        i = bisect.bisect_left(stamps, stamp)
        for j in (i, i - 1, i + 1):
            if 0 <= j < len(stamps) and abs(stamps[j] - stamp) <= self._tolerance:
                return self._scenes[j]
        return None

    def finish(self) -> AssemblySummary:
        """Write the open captures, link attempts, outcomes and truths; return the summary."""
        self._flush_older_than(2**63 - 1)
        self._scenes.sort(key=lambda s: s.stamp_ns)
        stamps = [s.stamp_ns for s in self._scenes]
        for attempt_id in sorted(self._attempts):
            self._link_attempt(self._attempts[attempt_id], stamps)
        for outcome in self._outcomes.values():
            reason = f"outcome of attempt {outcome.attempt_id}, which is not in this source"
            self._quarantine_linked(q.ORPHAN_OUTCOME, reason, outcome)
        for truth in self._truths.values():
            reason = f"sim truth of attempt {truth.attempt_id}, which did not become a pick"
            self._quarantine_linked(q.ORPHAN_SIM_TRUTH, reason, truth)
        return self.summary

    def _quarantine_linked(self, kind: str, reason: str, linked: _Linked) -> None:
        self.summary.quarantined.append(
            q.QuarantineRecord(kind, reason, linked.topic, linked.stamp_ns, linked.offset)
        )

    def _link_attempt(self, attempt: _Linked, stamps: list[int]) -> None:
        values = attempt.values
        scene = self._scene_near(values["scene_stamp_ns"], stamps)
        if scene is None:
            wanted = values["scene_stamp_ns"]
            reason = f"attempt {attempt.attempt_id}: no scene with capture stamp {wanted} in this source"
            self._quarantine_linked(q.ORPHAN_ATTEMPT, reason, attempt)
            return  # its outcome and truth stay unlinked and are quarantined as orphans
        outcome = self._outcomes.pop(attempt.attempt_id, None)
        if outcome is None:
            reason = f"attempt {attempt.attempt_id} has no outcome in this source"
            self._quarantine_linked(q.MISSING_OUTCOME, reason, attempt)
            return
        try:
            code = Outcome(outcome.values["code"])
        except ValueError:
            code = None
        if code is None or code.code_name != outcome.values["code_name"]:
            number, name = outcome.values["code"], outcome.values["code_name"]
            reason = f"outcome code {number} named {name!r} is not a known code"
            self._quarantine_linked(q.BAD_OUTCOME, reason, outcome)
            self._quarantine_linked(
                q.MISSING_OUTCOME, f"attempt {attempt.attempt_id}: its outcome is invalid", attempt
            )
            return
        pick_id = pick_key(self._cell_id, attempt.attempt_id)
        part = {"cell_id": self._cell_id, "date": scene.date}
        pick = {k: v for k, v in values.items() if k != "scene_stamp_ns"}
        self._emit(
            "picks",
            {
                **part,
                **pick,
                "pick_id": pick_id,
                "scene_id": scene.scene_id,
                "attempt_id": attempt.attempt_id,
                "outcome_stamp": outcome.values["outcome_stamp"],
                "outcome": int(code),
                "outcome_code": code.code_name,
                "label": code is Outcome.SUCCESS,
                "lifted_instance_ids": outcome.values["lifted_instance_ids"],
                "duration": outcome.values["duration"],
                "source_id": self._source_id,
            },
        )
        self.summary.pick_ids.append(pick_id)
        truth = self._truths.pop(attempt.attempt_id, None)
        if truth is not None:
            self._emit(
                "sim_truth", {**part, **truth.values, "pick_id": pick_id, "attempt_id": attempt.attempt_id}
            )
