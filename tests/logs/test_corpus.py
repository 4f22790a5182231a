"""Every entry of the shared corpus of real logs (written by rosbag, rosbag2, libmcap, rosbag.js).

The corpus lives beside the checkout (``../shared/corpus``, in CI too) and is never copied into the
repository. ``corpus.json`` gives, per entry, the topics, types and counts reference readers report.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import pyarrow.parquet as pq
import pytest

from pickeval.logs.export import LOG_TIME_COLUMN, export_log
from pickeval.logs.inspect import inspect_log
from pickeval.logs.reader import LogReadError
from tests.support.shared import SHARED, require_shared

if TYPE_CHECKING:
    from pathlib import Path

CORPUS = SHARED / "corpus"
ENTRIES: list[dict[str, Any]] = (
    json.loads((CORPUS / "corpus.json").read_text()) if (CORPUS / "corpus.json").is_file() else []
)


def test_the_shared_corpus_is_there() -> None:
    # Without it every test below has no entries and would pass as nothing: in CI that is a failure.
    require_shared(CORPUS / "corpus.json")
    assert ENTRIES, f"{CORPUS / 'corpus.json'} lists no entries"


# example.bag records /rosout on 3 connections and /tf on 2; the reference count kept one connection
# per topic (1 and 1344). The bag's own chunk index, and the bz2 and lz4 copies of the same recording
# in the corpus, hold 10 and 2688: pickeval reads those.
CORRECTED_COUNTS = {"cruise-automation__rosbag.js/fixtures/example.bag": {"/rosout": 10, "/tf": 2688}}


def _expected(entry: dict[str, Any]) -> dict[str, tuple[str, int]]:
    counts = {t: (v["type"], v["count"]) for t, v in entry["expected_topics"].items()}
    for topic, count in CORRECTED_COUNTS.get(entry["path"], {}).items():
        counts[topic] = (counts[topic][0], count)
    return counts


def _ids(entry: dict[str, Any]) -> str:
    return str(entry["path"])


READABLE = [e for e in ENTRIES if e["readable_by_reference_readers"]]
UNREADABLE = [e for e in ENTRIES if not e["readable_by_reference_readers"]]


@pytest.mark.parametrize("entry", READABLE, ids=_ids)
def test_inspect_reports_the_reference_topics_types_and_counts(entry: dict[str, Any]) -> None:
    report = inspect_log(CORPUS / entry["path"], decode=True)  # decode: every message must deserialise
    got = {t.topic: (t.msgtype, t.read) for t in report.topics}
    assert got == _expected(entry)
    assert report.messages_read == sum(c for _, c in _expected(entry).values())
    assert report.counts_agree is not False
    assert report.losses == []
    assert all(t.undecoded_reason is None for t in report.topics)


@pytest.mark.parametrize("entry", UNREADABLE, ids=_ids)
def test_unreadable_entries_are_refused_in_one_line(entry: dict[str, Any]) -> None:
    path = CORPUS / entry["path"]
    with pytest.raises(LogReadError) as info:
        inspect_log(path)
    assert str(info.value).startswith(f"{path}: ")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("entry", [e for e in READABLE if e["expected_topics"]], ids=_ids)
def test_export_writes_one_table_per_topic_with_the_reference_rows(
    entry: dict[str, Any], tmp_path: Path
) -> None:
    expected = _expected(entry)
    result = export_log(CORPUS / entry["path"], list(expected), tmp_path)
    assert result.missing_topics == []
    rows = {t.topic: pq.read_metadata(t.path).num_rows for t in result.tables}
    assert rows == {topic: count for topic, (_, count) in expected.items()}
    for table in result.tables:
        schema = pq.read_schema(table.path)
        assert schema.names[0] in (LOG_TIME_COLUMN, f"_{LOG_TIME_COLUMN}")
        assert schema.metadata[b"pickeval.msgtype"].decode() == expected[table.topic][0]


RECORDING = "cruise-automation__rosbag.js/fixtures/example.bag"
COPIES = (
    "cruise-automation__rosbag.js/fixtures/example-bz2.bag",
    "cruise-automation__rosbag.js/fixtures/example-lz4.bag",
)


def test_pickeval_reads_the_corrected_counts_from_every_copy_of_the_recording() -> None:
    """The correction is what pickeval reads, from the plain bag and its bz2 and lz4 copies alike,
    and what the bag's own index says; the reference readers' counts of the copies agree with it."""
    require_shared(CORPUS / "corpus.json")
    by_path = {e["path"]: e for e in ENTRIES}
    corrected = CORRECTED_COUNTS[RECORDING]
    reports = {path: inspect_log(CORPUS / path, decode=True) for path in (RECORDING, *COPIES)}
    for path, report in reports.items():
        read = {t.topic: t.read for t in report.topics}
        indexed = {t.topic: t.expected for t in report.topics}
        assert {topic: read[topic] for topic in corrected} == corrected, path
        assert report.count_source == "bag index"
        assert {topic: indexed[topic] for topic in corrected} == corrected, path
    seen = {path: {(t.topic, t.msgtype, t.read) for t in r.topics} for path, r in reports.items()}
    assert seen[COPIES[0]] == seen[RECORDING] == seen[COPIES[1]]  # compression changes nothing read
    for copy in COPIES:
        assert {t: by_path[copy]["expected_topics"][t]["count"] for t in corrected} == corrected
