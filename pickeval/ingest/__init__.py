"""Ingest: messages of pick-cell logs -> rows of the lake.

`ingest` reads every log under some paths (through `pickeval.logs`), maps topics to the
roles of the log contract (`TopicMap`), associates scenes and picks, quarantines what cannot be
ingested with a reason, and commits each source into the lake (through `pickeval.lake`).
"""

from __future__ import annotations

from pickeval.ingest.pipeline import IngestOptions, IngestReport, ingest
from pickeval.ingest.results import SourceResult
from pickeval.ingest.topic_map import TopicMap, default_topic_map, load_topic_map

__all__ = [
    "IngestOptions",
    "IngestReport",
    "SourceResult",
    "TopicMap",
    "default_topic_map",
    "ingest",
    "load_topic_map",
]
