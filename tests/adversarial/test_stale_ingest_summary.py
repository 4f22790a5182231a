"""Issue 20, N24: a damaged copy kept back as ``held`` is counted and named in ingest's summary.

A good source is ingested, then truncated in place: the damaged read is held back (the lake keeps the
earlier rows), and the summary says so, names the source and why, and says that nothing was written,
instead of reporting the damaged read's scenes and picks as if they had been ingested. On local disk
and on S3 (`tests.support.lake_root`).
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

from rich.console import Console

from pickeval.cli.console import print_ingest_report
from pickeval.ingest.pipeline import IngestOptions, IngestReport, ingest
from pickeval.lake import Lake
from pickeval.lake.manifest import HELD
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from tests.support.lake_root import LakeRoot

OPTIONS = IngestOptions(topic_map=any_size_map())


def _printed(report: IngestReport) -> str:
    console = Console(file=io.StringIO(), record=True, width=400, color_system=None)
    print_ingest_report(report, console)
    return console.export_text()


def test_a_held_copy_is_counted_and_named(lake_root: LakeRoot) -> None:
    logs, lake = lake_root.scratch / "logs", lake_root.lake
    bag = logs / "cell" / "bag"
    write_cell_log(bag, scenes=6, start_ns=START_NS)
    write_cell_log(logs / "other" / "bag", scenes=2, start_ns=START_NS + 10**12)
    first = ingest([logs], lake, options=OPTIONS)
    assert first.summary().startswith("2 sources: 2 ingested (0 with losses), 0 already in the lake, 0 held")
    assert first.summary().endswith("8 scenes, 8 picks, 0 rows quarantined")

    (storage,) = bag.glob("*.mcap")
    storage.write_bytes(storage.read_bytes()[: storage.stat().st_size // 2])  # truncated in place
    report = ingest([logs], lake, options=OPTIONS)
    assert sorted(r.status for r in report.results) == sorted([HELD, "skipped"])
    assert Lake(lake).table("picks").num_rows == 8  # nothing written
    summary = report.summary()
    assert summary.startswith(
        f"2 sources: 0 ingested (0 with losses), 1 already in the lake, 1 held ({bag}: "
    )
    assert "a damaged copy" in summary and "the lake keeps its earlier rows" in summary
    assert summary.endswith("0 failed; nothing written to the lake")
    printed = _printed(report)
    assert f"held {bag}: read with losses" in printed  # the whole reason, on its own line
    assert summary in printed

    # The next run skips the held copy unread, and still names it as held, not as in the lake.
    again = ingest([logs], lake, options=OPTIONS)
    assert [r.name for r in again.held] == [str(bag)]
    prefix = "2 sources: 0 ingested (0 with losses), 1 already in the lake, 1 held"
    assert again.summary().startswith(f"{prefix} ({bag}: held back by an earlier run")
    assert again.summary().endswith("nothing written to the lake")
