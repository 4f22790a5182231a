"""Which lake snapshot an evaluation reads, and where it writes.

An evaluation reads one snapshot from its first read to its last (`pinned`): the picks, labels,
splits, features and stored predictions of one manifest version, which its rows record as
``lake_version``. That is the version read *before* the run writes anything: the predictions it
stores and its own rows are commits after it, and a run of ``--as-of`` that version reads the same
inputs again (the predictions it computed are computed again from the same features).

It writes to the latest lake (`latest`): a lake read as of an old version is read-only, and a commit
is never made as if the lake were still at that version. The rows of a run ``--as-of V`` are stored
in the latest lake with ``lake_version`` V; the predictions it scored are not stored when the
``picks`` table changed after V (they would be recorded against the latest picks' sources, which
they were not scored from).
"""

from __future__ import annotations

from pickeval.lake import Lake

__all__ = ["latest", "picks_unchanged", "pinned"]


def pinned(lake: Lake) -> Lake:
    """``lake`` read at one snapshot for a whole run: its own ``as_of``, else the version it is at
    now (a lake with no commit yet is returned as it is: it has nothing to evaluate)."""
    if lake.as_of is not None:
        return lake
    version = lake.version
    return lake if version is None else Lake(lake.path, as_of=version)


def latest(lake: Lake) -> Lake:
    """The lake at its latest snapshot, where a run's rows are committed."""
    return lake if lake.as_of is None else Lake(lake.path)


def picks_unchanged(read: Lake, write: Lake) -> bool:
    """Whether the ``picks`` table of the latest lake ``write`` is the one the snapshot ``read`` read:
    only then are scores of ``read``'s picks stored as the latest picks' predictions."""
    return read.snapshot().table_versions.get("picks") == write.snapshot().table_versions.get("picks")
