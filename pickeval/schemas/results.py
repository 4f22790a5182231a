"""Arrow schemas of the tables that models and evaluations write: ``splits``, ``predictions``,
``candidate_predictions``, ``evaluations``, and the checkpoint registry ``checkpoints``.

They live in the lake beside the ingest tables, hive-partitioned by ``cell_id`` and ``date`` like them,
but no ingest writes them: their files are named ``split-*``, ``pred-*`` and ``eval-*`` (never
``part-<hex>.parquet``), so the lake reads every one of their files as committed. An evaluation run
spans cells, so its rows sit in the partition ``cell_id=_all`` and ``date`` = the day of the run.
"""

from __future__ import annotations

import pyarrow as pa

from pickeval.schemas.lake import PARTITION_COLUMNS, with_format_version

__all__ = [
    "ADDED_COLUMNS",
    "ALL_CELLS",
    "CANDIDATE_PREDICTIONS",
    "CHECKPOINTS",
    "EVALUATIONS",
    "POLICY_EVALUATIONS",
    "PREDICTIONS",
    "RESULT_TABLES",
    "ROLES",
    "SPLITS",
    "result_file_schema",
]

ROLES: tuple[str, ...] = ("train", "validation", "test")
ALL_CELLS = "_all"
"""The ``cell_id`` partition of rows that span cells (evaluation runs)."""

_PARTITION_FIELDS = [pa.field("cell_id", pa.string(), nullable=False), pa.field("date", pa.string())]

SPLITS = pa.schema(
    [
        pa.field("split", pa.string(), nullable=False),
        pa.field("pick_id", pa.string(), nullable=False),
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("role", pa.string(), nullable=False),  # train, validation or test
        pa.field("group_key", pa.string()),  # what was hashed or compared: scene, block, day, cell
        pa.field("rule", pa.string()),  # canonical JSON of the split rule (one per split)
        *_PARTITION_FIELDS,
    ]
)

PREDICTIONS = pa.schema(
    [
        pa.field("model_id", pa.string(), nullable=False),  # checkpoint content hash, or picker/oracle
        pa.field("model_name", pa.string()),
        pa.field("model_kind", pa.string()),  # picker, oracle, shallow, ...
        pa.field("pick_id", pa.string(), nullable=False),
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("score", pa.float64(), nullable=False),  # probability of success (picker: its score)
        # The source of the picks row scored: a re-ingested source (new source_id) makes the row stale.
        pa.field("source_id", pa.string()),
        *_PARTITION_FIELDS,
    ]
)

CANDIDATE_PREDICTIONS = pa.schema(
    [
        pa.field("model_id", pa.string(), nullable=False),
        pa.field("model_name", pa.string()),
        pa.field("model_kind", pa.string()),
        # The candidate scored: a row of the `candidates` table, keyed by (scene_id, candidate_index).
        pa.field("candidate_index", pa.int32(), nullable=False),
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("score", pa.float64(), nullable=False),  # probability of success (picker: its score)
        # The source of the scene's rows (scenes.source_id): a re-ingested source makes the row stale.
        pa.field("source_id", pa.string()),
        *_PARTITION_FIELDS,
    ]
)
"""The ``PREDICTIONS`` columns for every logged candidate of a scene (``pickeval predict
--candidates``), ``candidate_index`` in place of ``pick_id``; files are named ``cpred-*``."""

EVALUATIONS = pa.schema(
    [
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("created_at", pa.timestamp("us", tz="UTC")),
        pa.field("model_id", pa.string(), nullable=False),
        pa.field("model_name", pa.string()),
        pa.field("baseline_id", pa.string()),
        pa.field("split", pa.string()),
        pa.field("role", pa.string()),
        pa.field("slice_column", pa.string()),  # '' for all picks of the run
        pa.field("slice_value", pa.string()),
        pa.field("metric", pa.string(), nullable=False),
        pa.field("value", pa.float64()),
        pa.field("low", pa.float64()),
        pa.field("high", pa.float64()),
        pa.field("n", pa.int64()),
        pa.field("n_success", pa.int64()),
        pa.field("n_failure", pa.int64()),
        pa.field("method", pa.string()),
        # The lake snapshot (manifest version) the run read; null in rows of an older pickeval.
        pa.field("lake_version", pa.int64()),
        *_PARTITION_FIELDS,
    ]
)

CHECKPOINTS = pa.schema(
    [
        pa.field("checkpoint_id", pa.string(), nullable=False),  # sha256 over the folder's files
        pa.field("model_id", pa.string()),  # the checkpoint's own content hash ('' when unreadable)
        pa.field("path", pa.string()),
        pa.field("kind", pa.string()),  # shallow, deep, ... ('' when unreadable)
        pa.field("name", pa.string()),
        pa.field("created", pa.timestamp("us", tz="UTC")),  # when its pickeval-model.json was written
        pa.field("recorded_at", pa.timestamp("us", tz="UTC")),
        pa.field("status", pa.string()),  # evaluated or failed
        pa.field("error", pa.string()),
        pa.field("run_id", pa.string()),  # the evaluation run, when evaluated
        pa.field("split", pa.string()),
        pa.field("test_set", pa.string()),  # when evaluated: sha256 prefix over the sorted test pick ids
        pa.field("test_picks", pa.int64()),  # ... and how many there were (rows compare on equal sets)
        *_PARTITION_FIELDS,
    ]
)
"""The checkpoint registry of `pickeval reeval`: one row per attempt; a checkpoint's newest row is
its state. Rows sit in the partition ``cell_id=_all``, ``date`` = the day of the attempt."""

POLICY_EVALUATIONS = pa.schema(
    [
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("created_at", pa.timestamp("us", tz="UTC")),
        pa.field("model_id", pa.string(), nullable=False),  # the target, or 'logging' for the log's own rates
        pa.field("model_name", pa.string()),
        pa.field("model_kind", pa.string()),
        pa.field("role", pa.string(), nullable=False),  # target or logging
        pa.field("rule", pa.string()),  # argmax or threshold
        pa.field("threshold", pa.float64()),  # the threshold rule's score below which it picks nothing
        pa.field("split", pa.string()),  # the split whose role's scenes were read ('' for all)
        pa.field("split_role", pa.string()),  # that role (test), or 'all'
        pa.field("rate", pa.string(), nullable=False),  # success or a failure code
        pa.field("estimator", pa.string(), nullable=False),  # ips, snips, dm, dr, ... or observed
        pa.field("estimate", pa.float64()),
        pa.field("low", pa.float64()),
        pa.field("high", pa.float64()),
        pa.field("status", pa.string(), nullable=False),  # ok, too_few or not_estimated
        pa.field("reason", pa.string()),  # why too_few or not_estimated ('' when ok)
        pa.field("truth", pa.float64()),  # the one-step truth where the cell logs candidate_truth
        pa.field("effective_sample_size", pa.float64()),
        pa.field("matches", pa.int64()),
        pa.field("n_scenes", pa.int64()),  # the logged scenes the estimate read
        pa.field("n_groups", pa.int64()),  # the totes the bootstrap resampled
        pa.field("accepted_share", pa.float64()),  # share of scenes the target picks in (threshold)
        pa.field("reward_model_id", pa.string()),  # the predictions DM and the DR family used
        pa.field("confidence", pa.float64()),
        pa.field("n_replicates", pa.int64()),
        pa.field("seed", pa.int64()),
        pa.field("logging_policies", pa.string()),  # the policies of the logged picks, comma-separated
        pa.field("source_set", pa.string()),  # sha256 prefix over the sorted committed source ids read
        pa.field("n_sources", pa.int64()),
        pa.field("lake_version", pa.int64()),  # the snapshot the run read, as in ``evaluations``
        *_PARTITION_FIELDS,
    ]
)
"""Off-policy estimates of each model as the picker (`pickeval policy-eval`): one row per run, target,
rate and estimator, beside the logging policy's observed rates (``role = 'logging'``, estimator
``observed``). Rows sit in the partition ``cell_id=_all``, ``date`` = the day of the run; files are
named ``peval-*``."""

ADDED_COLUMNS: dict[str, tuple[str, ...]] = {
    "evaluations": ("lake_version",),
    "policy_evaluations": ("lake_version",),
}
"""Nullable columns a table gained after its files were first written: a file of an older pickeval
lacks them and reads them as null (`pickeval.lake.results.read_result`), so no format bump and no
migration; the reader says what null means (a run of an older pickeval: lake version not recorded)."""

RESULT_TABLES: dict[str, pa.Schema] = {
    "splits": SPLITS,
    "predictions": PREDICTIONS,
    "candidate_predictions": CANDIDATE_PREDICTIONS,
    "evaluations": EVALUATIONS,
    "checkpoints": CHECKPOINTS,
    "policy_evaluations": POLICY_EVALUATIONS,
}


def result_file_schema(table: str) -> pa.Schema:
    """The schema of one Parquet file of ``table``: partition columns removed, format version set."""
    schema = RESULT_TABLES[table]
    return with_format_version(pa.schema([f for f in schema if f.name not in PARTITION_COLUMNS]))
