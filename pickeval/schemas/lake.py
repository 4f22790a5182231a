"""Arrow schemas of the lake tables.

The lake is a folder with one subfolder per table, each hive-partitioned by ``cell_id`` and ``date``
(``scenes/cell_id=cell-a/date=2026-03-02/part-<source>.parquet``). The partition columns are part of the
schemas below; writers move them into the path and readers (pyarrow, DuckDB, Spark) put them back.
Every file records ``FORMAT_VERSION`` in its key-value metadata.

Keys: ``scene_id`` is derived from ``(cell_id, capture stamp)`` and ``pick_id`` from
``(cell_id, attempt_id)`` (see :func:`scene_key` and :func:`pick_key`), so re-ingesting a source, or the
same scene arriving in another file, yields the same keys.
"""

from __future__ import annotations

import hashlib

import pyarrow as pa

from pickeval.errors import LakeError
from pickeval.schemas.outcomes import FAILURE_CODES
from pickeval.schemas.version import FORMAT_VERSION, FORMAT_VERSION_KEY

PARTITION_COLUMNS: tuple[str, ...] = ("cell_id", "date")


def scene_key(cell_id: str, stamp_ns: int) -> str:
    """Stable scene id: 16 hex digits of a hash of the cell and the capture stamp."""
    return hashlib.blake2b(f"{cell_id}|{stamp_ns}".encode(), digest_size=8).hexdigest()


def pick_key(cell_id: str, attempt_id: int) -> str:
    """Stable pick id: 16 hex digits of a hash of the cell and the attempt id."""
    return hashlib.blake2b(f"{cell_id}|attempt|{attempt_id}".encode(), digest_size=8).hexdigest()


_PARTITION_FIELDS = [pa.field("cell_id", pa.string(), nullable=False), pa.field("date", pa.string())]
_TIMESTAMP = pa.timestamp("ns", tz="UTC")

SCENES = pa.schema(
    [
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("stamp", _TIMESTAMP, nullable=False),
        pa.field("stamp_ns", pa.int64(), nullable=False),
        pa.field("source_id", pa.string(), nullable=False),  # content hash of the source, see manifest
        pa.field("width", pa.int32()),
        pa.field("height", pa.int32()),
        pa.field("fx", pa.float64()),
        pa.field("fy", pa.float64()),
        pa.field("cx", pa.float64()),
        pa.field("cy", pa.float64()),
        pa.field("has_rgb", pa.bool_()),
        pa.field("has_depth", pa.bool_()),
        pa.field("has_instances", pa.bool_()),
        pa.field("segment_count", pa.int32()),
        pa.field("candidate_count", pa.int32()),
        *_PARTITION_FIELDS,
    ]
)

SCENE_IMAGES = pa.schema(
    [
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("codec", pa.string(), nullable=False),  # see pickeval.schemas.images
        pa.field("width", pa.int32()),
        pa.field("height", pa.int32()),
        pa.field("rgb", pa.binary()),  # HxWx3 uint8, RGB order
        pa.field("depth", pa.binary()),  # HxW uint16, millimetres, 0 = invalid
        pa.field("instances", pa.binary()),  # HxW uint16 instance ids, 0 = background
        *_PARTITION_FIELDS,
    ]
)

SEGMENTS = pa.schema(
    [
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("instance_id", pa.int32(), nullable=False),
        pa.field("semantic_class", pa.int16()),
        pa.field("class_name", pa.string()),
        pa.field("confidence", pa.float32()),
        pa.field("pixel_count", pa.int32()),
        *_PARTITION_FIELDS,
    ]
)

_CANDIDATE_FIELDS = [
    pa.field("candidate_index", pa.int32(), nullable=False),
    pa.field("target_instance_id", pa.int32()),
    pa.field("pixel_u", pa.float32()),
    pa.field("pixel_v", pa.float32()),
    pa.field("x", pa.float32()),
    pa.field("y", pa.float32()),
    pa.field("z", pa.float32()),
    pa.field("approach_x", pa.float32()),
    pa.field("approach_y", pa.float32()),
    pa.field("approach_z", pa.float32()),
    pa.field("wrist_rotation", pa.float32()),
    pa.field("cup_mask", pa.int64()),
    pa.field("cup_count", pa.int16()),
    pa.field("score", pa.float32()),
]

CANDIDATES = pa.schema(
    [pa.field("scene_id", pa.string(), nullable=False), *_CANDIDATE_FIELDS, *_PARTITION_FIELDS]
)

PICKS = pa.schema(
    [
        pa.field("pick_id", pa.string(), nullable=False),
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("attempt_id", pa.int64(), nullable=False),
        pa.field("attempt_stamp", _TIMESTAMP),
        pa.field("outcome_stamp", _TIMESTAMP),
        pa.field("policy", pa.string()),
        *_CANDIDATE_FIELDS,
        pa.field("cup_x", pa.list_(pa.float32())),
        pa.field("cup_y", pa.list_(pa.float32())),
        pa.field("cup_radius", pa.float32()),
        # The tote presented at the station (format 3): an identifier for grouping, never a model input;
        # null where the cell's logs do not name it.
        pa.field("tote_id", pa.string()),
        # The logging policy's probability of executing this candidate among its scene's (format 4), for
        # off-policy evaluation; `propensity_source` says where it came from (PROPENSITY_SOURCES), and
        # both are null where neither the log nor the policy tells it. The parameters of the policy that
        # has them (null otherwise). Never model inputs.
        pa.field("propensity", pa.float64()),
        pa.field("propensity_source", pa.string()),
        pa.field("policy_epsilon", pa.float64()),
        pa.field("policy_temperature", pa.float64()),
        pa.field("outcome", pa.int16()),
        pa.field("outcome_code", pa.string()),
        pa.field("label", pa.bool_()),  # outcome == success
        pa.field("lifted_instance_ids", pa.list_(pa.int32())),
        pa.field("duration", pa.float32()),
        pa.field("source_id", pa.string(), nullable=False),
        *_PARTITION_FIELDS,
    ]
)

SIM_TRUTH = pa.schema(
    [
        pa.field("pick_id", pa.string(), nullable=False),
        pa.field("attempt_id", pa.int64(), nullable=False),
        pa.field("target_item", pa.int64()),
        pa.field("cup_seal", pa.list_(pa.float32())),
        pa.field("cup_item", pa.list_(pa.int64())),
        pa.field("lift_force", pa.float32()),
        pa.field("required_force", pa.float32()),
        pa.field("force_margin", pa.float32()),
        pa.field("torque_margin", pa.float32()),
        pa.field("lifted_items", pa.list_(pa.int64())),
        pa.field("p_success", pa.float32()),
        pa.field("code_name", pa.string()),
        # The target's hidden properties (format 2); null in logs of cells that did not record them.
        pa.field("target_class", pa.int16()),
        pa.field("porosity", pa.float32()),
        pa.field("wrap", pa.float32()),
        pa.field("mass_kg", pa.float32()),
        pa.field("nominal_mass_kg", pa.float32()),
        pa.field("com_x_m", pa.float32()),
        pa.field("com_y_m", pa.float32()),
        pa.field("com_pick_distance_m", pa.float32()),
        pa.field("compliance", pa.float32()),
        pa.field("fragility", pa.float32()),
        pa.field("fill", pa.float32()),  # NaN for items that are not containers
        pa.field("p_success_benign", pa.float32()),
        pa.field("p_rider", pa.float32()),  # format 3: an item resting on the target rides along
        *_PARTITION_FIELDS,
    ]
)

CANDIDATE_TRUTH_CODES: tuple[str, ...] = tuple(o.code_name for o in FAILURE_CODES)
"""The failure codes whose probability ``candidate_truth`` carries (``p_<code>``), in `Outcome` order."""

CANDIDATE_TRUTH = pa.schema(
    [
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("candidate_index", pa.int32(), nullable=False),  # as in ``candidates``
        # The outcome distribution had this candidate been executed (synthetic cells only, optional:
        # ``CandidateTruth`` messages); a code the cell does not give reads null. Never a model input.
        pa.field("p_success", pa.float32()),
        *(pa.field(f"p_{code}", pa.float32()) for code in CANDIDATE_TRUTH_CODES),
        *_PARTITION_FIELDS,
    ]
)

QUARANTINE = pa.schema(
    [
        pa.field("source_id", pa.string(), nullable=False),
        pa.field("source_path", pa.string()),
        pa.field("topic", pa.string()),
        pa.field("stamp_ns", pa.int64()),  # log time of the message, if known
        pa.field("offset", pa.int64()),  # byte offset in the file, if known
        pa.field("kind", pa.string()),  # e.g. orphan_attempt, duplicate, bad_image, truncated
        pa.field("reason", pa.string()),
        *_PARTITION_FIELDS,
    ]
)

MANIFEST = pa.schema(
    [
        pa.field("source_id", pa.string(), nullable=False),  # sha256 of the source's bytes
        pa.field("path", pa.string(), nullable=False),
        pa.field("size", pa.int64()),
        pa.field("reader", pa.string()),
        pa.field("status", pa.string()),  # ok, partial, failed, superseded
        pa.field("counts", pa.string()),  # JSON: rows per table, messages per topic
        pa.field("message", pa.string()),
        pa.field("ingested_at", _TIMESTAMP),
        pa.field("pickeval_version", pa.string()),
    ]
)

TABLES: dict[str, pa.Schema] = {
    "scenes": SCENES,
    "scene_images": SCENE_IMAGES,
    "segments": SEGMENTS,
    "candidates": CANDIDATES,
    "picks": PICKS,
    "sim_truth": SIM_TRUTH,
    "candidate_truth": CANDIDATE_TRUTH,
    "quarantine": QUARANTINE,
}
"""The partitioned tables; the manifest is a single unpartitioned table."""


def with_format_version(schema: pa.Schema) -> pa.Schema:
    """``schema`` with pickeval's format version in its key-value metadata."""
    meta = dict(schema.metadata or {})
    meta[FORMAT_VERSION_KEY] = str(FORMAT_VERSION).encode()
    return schema.with_metadata(meta)


def file_schema(table: str) -> pa.Schema:
    """The schema of one Parquet file of ``table``: partition columns removed, format version set."""
    try:
        schema = TABLES[table]
    except KeyError as err:
        msg = f"unknown lake table {table!r}; tables: {', '.join(TABLES)}"
        raise LakeError(msg) from err
    keep = [f for f in schema if f.name not in PARTITION_COLUMNS]
    return with_format_version(pa.schema(keep))
