"""Scene association: messages of one source -> rows of scenes, scene_images, segments, candidates, picks.

- The messages of one capture (colour, depth, instances, camera_info, segments, candidates) carry its
  capture stamp in ``header.stamp``; those within ``association_tolerance`` of the first one form a
  scene, whose stamp is the colour image's (else the earliest member's).
- An attempt links to the scene whose stamp is within the tolerance of its ``scene_stamp``, an outcome
  and the hidden physics (``sim_truth``) to the attempt with their ``attempt_id``; the per-candidate
  truth (``candidate_truth``) to its scene by ``scene_stamp`` too.
- Everything that does not fit (orphans, duplicates, images of the wrong size or encoding, late
  messages) becomes a `QuarantineRecord`.

Captures are written as the log goes by: once the log time is ``flush_after_ns`` past a capture it is
complete, so a source's images never pile up in memory. Attempts, outcomes and truths are small and are
linked at :meth:`SceneAssembler.finish`, when every scene of the source is known
(:mod:`pickeval.ingest.picks`).

Images are encoded as they arrive, with the codec the ingest chose for their ``scene_images`` column
(:func:`pickeval.schemas.images.scene_codecs`); the row's ``codec`` names them. Given an executor,
the encoding runs there (zstd and lz4 release the GIL), beside the reading and decoding of the next
messages; a capture waits for its blobs only when it is written.
"""

from __future__ import annotations

import bisect
from collections import deque
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from pickeval.errors import DecodeError
from pickeval.ingest import decode
from pickeval.ingest import quarantine as q
from pickeval.ingest.candidate_truth import CandidateTruthLinker
from pickeval.ingest.picks import Message, PickLinker, SceneKey
from pickeval.ingest.topic_map import (
    ATTEMPT,
    CAMERA_INFO,
    CANDIDATE_TRUTH,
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
from pickeval.schemas.lake import scene_key

if TYPE_CHECKING:
    from collections.abc import Callable
    from concurrent.futures import Executor

    from pickeval.schemas.camera import Intrinsics

_COLUMN_OF_ROLE = {COLOR: "rgb", DEPTH: "depth", INSTANCES: "instances"}
DEFAULT_FLUSH_AFTER_NS = 5_000_000_000
"""A capture is complete once the log is this far past its stamp (log times lag by tens of ms)."""


@dataclass
class _Capture:
    anchor_ns: int
    stamps: dict[str, int] = field(default_factory=dict)
    offsets: dict[str, int | None] = field(default_factory=dict)
    blobs: dict[str, bytes | Future[bytes]] = field(default_factory=dict)
    sizes: dict[str, tuple[int, int]] = field(default_factory=dict)
    camera: Intrinsics | None = None
    segments: list[dict[str, Any]] | None = None
    candidates: list[dict[str, Any]] | None = None
    written: bool = False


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
        encoder: Executor | None = None,
    ) -> None:
        self._map = topic_map
        self._encoder = encoder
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
        self._scenes: list[SceneKey] = []  # sorted by stamp at finish
        self._last_camera: Intrinsics | None = None
        self._first_size: tuple[int, int] | None = None
        self.summary = AssemblySummary()
        self._picks = PickLinker(
            cell_id=cell_id,
            source_id=source_id,
            tolerance_ns=self._tolerance,
            accept=self._check_cell,
            emit=self._emit,
            quarantine=self.summary.quarantined.append,
        )
        self._candidate_truths = CandidateTruthLinker(
            cell_id=cell_id,
            tolerance_ns=self._tolerance,
            accept=self._check_cell,
            emit=self._emit,
            quarantine=self.summary.quarantined.append,
        )

    # --- intake -------------------------------------------------------------------------------------
    def add(self, role: str, item: Message) -> None:
        """Take one message of ``role``; messages must come in log-time order (as readers yield them)."""
        self._flush_older_than(item.log_time_ns - self._flush_after_ns)
        try:
            if role in SCENE_ROLES:
                self._add_scene_message(role, item)
            elif role == ATTEMPT:
                self._picks.add_attempt(item)
            elif role == OUTCOME:
                self._picks.add_outcome(item)
            elif role == SIM_TRUTH:
                self._picks.add_truth(item)
            elif role == CANDIDATE_TRUTH:
                self._candidate_truths.add(item)
        except DecodeError as err:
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
            codec = self._codecs[_COLUMN_OF_ROLE[role]]
            if self._encoder is None:
                capture.blobs[role] = encode_image(array, codec=codec)
            else:
                capture.blobs[role] = self._encoder.submit(encode_image, array, codec=codec)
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

    # --- captures -> scenes -------------------------------------------------------------------------
    def _flush_older_than(self, limit_ns: int) -> None:
        while self._open and self._open[0].anchor_ns < limit_ns:
            self._write_capture(self._open.popleft())

    def _expected_size(self, capture: _Capture) -> tuple[int, int] | None:
        if self._map.image_width is not None and self._map.image_height is not None:
            return (self._map.image_width, self._map.image_height)
        camera = capture.camera or self._last_camera
        if camera is not None:
            return (camera.width, camera.height)
        return self._first_size

    def _write_capture(self, capture: _Capture) -> None:
        capture.written = True
        for role, blob in capture.blobs.items():
            if isinstance(blob, Future):
                capture.blobs[role] = blob.result()
        if capture.camera is not None:
            self._last_camera = capture.camera
        if set(capture.stamps) <= {CAMERA_INFO}:
            return  # a lone (latched) camera_info only updates the intrinsics
        stamp = capture.stamps.get(COLOR, min(capture.stamps.values()))
        count = len(capture.candidates) if capture.candidates is not None else None
        scene = SceneKey(stamp, scene_key(self._cell_id, stamp), q.utc_date(stamp), count)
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

    def _emit_scene(self, scene: SceneKey, capture: _Capture, size: tuple[int, int] | None) -> None:
        part = {"scene_id": scene.scene_id, "cell_id": self._cell_id, "date": scene.date}
        camera = capture.camera or self._last_camera
        segments, candidates = capture.segments or [], capture.candidates or []
        width: int | None
        height: int | None
        if size is not None:
            width, height = size
        else:
            width, height = (camera.width, camera.height) if camera is not None else (None, None)
        self._emit(
            "scenes",
            {
                **part,
                "stamp": scene.stamp_ns,
                "stamp_ns": scene.stamp_ns,
                "source_id": self._source_id,
                "width": width,
                "height": height,
                **{k: getattr(camera, k) if camera is not None else None for k in ("fx", "fy", "cx", "cy")},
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

    # --- the end of the source ---------------------------------------------------------------------
    def finish(self) -> AssemblySummary:
        """Write the open captures, link attempts, outcomes and truths; return the summary."""
        self._flush_older_than(2**63 - 1)
        self.summary.pick_ids += self._picks.link(self._scenes)
        self._candidate_truths.link(self._scenes)
        return self.summary
