"""Version of pickeval's on-disk formats (lake tables, manifests, feature sets)."""

from __future__ import annotations

from pickeval.errors import FormatVersionError

__all__ = [
    "FORMAT_VERSION",
    "FORMAT_VERSION_KEY",
    "LAKE_FORMAT_KEY",
    "LAKE_FORMAT_VERSION",
    "FormatVersionError",
    "check_format_version",
    "check_lake_format",
]

FORMAT_VERSION = 4
"""Bumped whenever a lake table changes incompatibly; every Parquet file records it in its metadata.

2: ``sim_truth`` records the target's hidden properties (porosity, wrap, mass, centre of mass,
compliance, fragility, fill) and ``p_success_benign``.
3: ``picks`` records ``tote_id``, the tote presented at the station (``PickAttempt.tote_id``);
``sim_truth`` records ``p_rider``, the probability that an item resting on the target rides along.
4: ``picks`` records the logging policy's ``propensity`` of the executed candidate, where it came from
(``propensity_source``) and the policy's parameters (``policy_epsilon``, ``policy_temperature``);
``predictions`` records the ``source_id`` of the picks row it scored (a re-ingested source is
re-scored); ``checkpoints`` records the ``test_set`` and ``test_picks`` each evaluation ran on."""

FORMAT_VERSION_KEY = b"pickeval.format_version"

LAKE_FORMAT_VERSION = 5
"""Version of the lake's layout around the files (the files' columns are `FORMAT_VERSION`'s).

4: hive-partitioned Parquet, ``manifest.parquet`` as the commit record, leftovers told apart by name.
5: every table is a Delta table (``<table>/_delta_log``) and the manifest too (``manifest/``): a
commit is one Delta commit per table, then the manifest's, which records every table's version. A
format-4 lake becomes one with `pickeval lake migrate`, which rewrites no data file."""
LAKE_FORMAT_KEY = b"pickeval.lake_format_version"


def check_lake_format(found: int | str | bytes | None, *, where: str) -> None:
    """Raise a `FormatVersionError` saying how to migrate when ``found`` is not `LAKE_FORMAT_VERSION`."""
    if isinstance(found, bytes):
        found = found.decode(errors="replace")
    if found is not None and str(found) == str(LAKE_FORMAT_VERSION):
        return
    if found is None or str(found) == "4":
        msg = (
            f"{where}: a lake of format 4 (manifest.parquet), this pickeval reads lake format "
            f"{LAKE_FORMAT_VERSION} (Delta tables); convert it in place with "
            "`pickeval lake migrate --lake LAKE` (no data file is rewritten)"
        )
    else:
        msg = (
            f"{where}: lake format {found}, this pickeval reads {LAKE_FORMAT_VERSION}; read it with the "
            "pickeval release that wrote it, or re-ingest its logs into a new lake"
        )
    raise FormatVersionError(msg)


def check_format_version(found: int | str | bytes | None, *, where: str) -> None:
    """Raise a `FormatVersionError` with migration advice when `found` is not `FORMAT_VERSION`.

    The advice works whatever the lake holds: a lake of another format version cannot be changed in
    place by this pickeval (its manifest is of that version too), so the logs go into a new lake.
    """
    migrate = (
        "Re-ingest the source logs into a new lake with this pickeval (`pickeval ingest LOGS --lake "
        "NEW_LAKE`), or read this one with the pickeval release that wrote it"
    )
    if isinstance(found, bytes):
        found = found.decode(errors="replace")
    if found is None:
        key = FORMAT_VERSION_KEY.decode()
        msg = f"{where}: no {key} in its metadata; it was not written by pickeval. {migrate}."
        raise FormatVersionError(msg)
    try:
        version = int(found)
    except ValueError as err:
        msg = f"{where}: format_version {found!r} is not a number; it was not written by pickeval. {migrate}."
        raise FormatVersionError(msg) from err
    if version != FORMAT_VERSION:
        msg = f"{where}: format_version {found}, this pickeval reads {FORMAT_VERSION}. {migrate}."
        raise FormatVersionError(msg)
