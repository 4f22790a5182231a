"""Any topic of a log to a typed Parquet table (``pickeval export``).

The Arrow type of a topic comes from its message definition (the typestore's field descriptions), not
from the values: an empty topic still gets its full schema, and every file of a topic has the same one.
Nested messages become structs, arrays lists, ``uint8[]`` (image data) stays binary. A message type
with no fields becomes a null column (Parquet cannot store an empty struct). JSON topics become one
``json`` string column and topics nothing can decode one ``data`` binary column.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from rosbags.interfaces import Nodetype

from pickeval.errors import ConfigError
from pickeval.logs.reader import LogReadError, LogSource, ReadLoss, find_logs, open_log, search_logs
from pickeval.schemas.lake import with_format_version

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator
    from pathlib import Path

    from rosbags.interfaces.typing import FieldDesc
    from rosbags.typesys.store import Typestore

LOG_TIME_COLUMN = "log_time"
BATCH_ROWS = 64  # rows per record batch: 64 RGB frames of 612x512 are ~60 MB in memory
_BASE_TYPES: dict[str, pa.DataType] = {
    "bool": pa.bool_(),
    "byte": pa.uint8(),
    "char": pa.uint8(),
    "int8": pa.int8(),
    "uint8": pa.uint8(),
    "int16": pa.int16(),
    "uint16": pa.uint16(),
    "int32": pa.int32(),
    "uint32": pa.uint32(),
    "int64": pa.int64(),
    "uint64": pa.uint64(),
    "float32": pa.float32(),
    "float64": pa.float64(),
    "float128": pa.float64(),
    "string": pa.string(),
    "wstring": pa.string(),
}
_BYTE_TYPES = {"uint8", "byte", "char"}
_META_PREFIX = "pickeval."


class ExportError(LogReadError):
    """A topic cannot be exported; the message names the log, the topic and the reason."""


@dataclass
class TopicExport:
    topic: str
    path: Path
    rows: int


@dataclass
class LogExport:
    source: Path
    format: str
    tables: list[TopicExport] = field(default_factory=list)
    missing_topics: list[str] = field(default_factory=list)
    losses: list[ReadLoss] = field(default_factory=list)


def _field_type(store: Typestore, desc: FieldDesc, seen: tuple[str, ...]) -> pa.DataType:
    kind, detail = desc
    if kind == Nodetype.BASE:
        name = detail[0]
        return _BASE_TYPES[str(name)]
    if kind == Nodetype.NAME:
        return message_arrow_type(store, str(detail), seen)
    element = detail[0]
    if element[0] == Nodetype.BASE and element[1][0] in _BYTE_TYPES:
        return pa.binary()
    return pa.list_(_field_type(store, cast("FieldDesc", element), seen))


def message_arrow_type(store: Typestore, msgtype: str, seen: tuple[str, ...] = ()) -> pa.DataType:
    """The Arrow type of ``msgtype``: a struct of its fields (null for a type without fields)."""
    if msgtype in seen:
        msg = f"{msgtype} contains itself ({' -> '.join((*seen, msgtype))}); it has no finite Arrow type"
        raise ExportError(msg)
    _, fields = store.fielddefs[msgtype]
    if not fields:
        return pa.null()
    return pa.struct([pa.field(name, _field_type(store, desc, (*seen, msgtype))) for name, desc in fields])


def topic_schema(source: LogSource, topic: str) -> pa.Schema:
    """The table schema of ``topic``: ``log_time`` and the message's top-level fields as columns."""
    info = source.topics[topic]
    store = source.typestore_for(topic)
    time_field = pa.field(LOG_TIME_COLUMN, pa.timestamp("ns", tz="UTC"), nullable=False)
    if store is None:
        column = pa.field("json", pa.string()) if info.encoding == "json" else pa.field("data", pa.binary())
        fields = [time_field, column]
    else:
        msg_type = message_arrow_type(store, info.msgtype)
        columns = list(msg_type) if pa.types.is_struct(msg_type) else []
        if any(f.name == LOG_TIME_COLUMN for f in columns):
            time_field = time_field.with_name(f"_{LOG_TIME_COLUMN}")
        fields = [time_field, *columns]
    meta = {
        f"{_META_PREFIX}source": str(source.path),
        f"{_META_PREFIX}log_format": source.format,
        f"{_META_PREFIX}topic": topic,
        f"{_META_PREFIX}msgtype": info.msgtype,
    }
    return with_format_version(pa.schema(fields, metadata=meta))


def to_python(value: Any, arrow_type: pa.DataType) -> Any:
    """A decoded message value as the Python structure pyarrow builds ``arrow_type`` from."""
    if pa.types.is_null(arrow_type) or value is None:
        return None
    if pa.types.is_struct(arrow_type):
        return {f.name: to_python(getattr(value, f.name), f.type) for f in arrow_type}
    if pa.types.is_binary(arrow_type):
        return value.tobytes() if isinstance(value, np.ndarray) else bytes(value)
    if pa.types.is_list(arrow_type):
        element = arrow_type.value_type
        if isinstance(value, np.ndarray) and not pa.types.is_struct(element):
            return value.tolist()
        return [to_python(v, element) for v in value]
    return value


def topic_file_name(topic: str) -> str:
    """``/camera/color/image_raw`` -> ``camera__color__image_raw.parquet``."""
    stem = "__".join(part for part in topic.split("/") if part) or "root"
    return re.sub(r"[^A-Za-z0-9_.-]", "_", stem) + ".parquet"


def parse_time(text: str, *, option: str = "time") -> int:
    """An ISO 8601 time (``2026-03-02T10:00:00``, naive means UTC) as ns since the epoch; a refusal
    names ``option`` (``--start``)."""
    try:
        moment = datetime.fromisoformat(text)
    except ValueError as err:
        msg = f"{option} {text!r} is not ISO 8601 (e.g. 2026-03-02T10:00:00Z)"
        raise ConfigError(msg) from err
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=UTC)
    delta = moment - datetime(1970, 1, 1, tzinfo=UTC)
    return (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1_000


class _TableWriter:
    """Writes one topic's table to a temporary file, renamed into place when complete."""

    def __init__(self, path: Path, schema: pa.Schema) -> None:
        self.path = path
        self.schema = schema
        self.tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        self.writer = pq.ParquetWriter(self.tmp, schema, compression="zstd")
        self.rows = 0
        self._fields = list(schema)
        self._columns: list[list[Any]] = [[] for _ in self._fields]

    def add(self, log_time_ns: int, message: Any) -> None:
        self._columns[0].append(log_time_ns)
        for i, column in enumerate(self._fields[1:], start=1):
            self._columns[i].append(self._value(column, message))
        self.rows += 1
        if len(self._columns[0]) >= BATCH_ROWS:
            self.flush()

    def _value(self, column: pa.Field, message: Any) -> Any:
        if column.name == "json" and pa.types.is_string(column.type) and isinstance(message, dict | list):
            return json.dumps(message)
        if column.name == "data" and isinstance(message, bytes):
            return message
        return to_python(getattr(message, column.name), column.type)

    def flush(self) -> None:
        if not self._columns[0]:
            return
        arrays = [pa.array(values, type=f.type) for values, f in zip(self._columns, self.schema, strict=True)]
        self.writer.write_batch(pa.record_batch(arrays, schema=self.schema))
        self._columns = [[] for _ in self._fields]

    def commit(self) -> None:
        self.flush()
        self.writer.close()
        self.tmp.replace(self.path)

    def abort(self) -> None:
        self.writer.close()
        self.tmp.unlink(missing_ok=True)


def export_log(
    path: Path,
    topics: Iterable[str],
    out_dir: Path,
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
) -> LogExport:
    """Write one Parquet table per topic of ``path`` into ``out_dir``; raises ``LogReadError``."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f"{out_dir}: cannot create the output folder ({err.strerror or err}); pass a writable --out"
        raise ExportError(msg) from err
    with open_log(path) as source:
        result = LogExport(source.path, source.format)
        wanted = [t for t in dict.fromkeys(topics) if t in source.topics]
        result.missing_topics = [t for t in dict.fromkeys(topics) if t not in source.topics]
        writers = {t: _TableWriter(out_dir / topic_file_name(t), topic_schema(source, t)) for t in wanted}
        try:
            for item in _messages(source, wanted, start_ns, end_ns):
                writers[item.topic].add(item.log_time_ns, item.message)
        except BaseException:
            for writer in writers.values():
                writer.abort()
            raise
        for topic, writer in writers.items():
            writer.commit()
            result.tables.append(TopicExport(topic, writer.path, writer.rows))
        result.losses = list(source.losses)
    return result


def _messages(
    source: LogSource, topics: list[str], start_ns: int | None, end_ns: int | None
) -> Iterator[Any]:
    if topics:
        yield from source.messages(topics, start_ns=start_ns, end_ns=end_ns)


def export_paths(
    paths: Iterable[Path],
    topics: Iterable[str],
    out_dir: Path,
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
) -> tuple[list[LogExport], list[str]]:
    """Export every log under ``paths``: into ``out_dir`` for one log, ``out_dir/<log name>/`` for several.

    Returns the exports and one line (``path: reason``) per log that could not be read.
    """
    paths = list(paths)
    topics = list(topics)
    errors = [
        f"{p}: no .bag, .db3 or .mcap logs and no rosbag2 directory under it"
        for p in paths
        if p.is_dir() and not find_logs([p])
    ]
    search = search_logs(paths)
    errors += search.skipped_lines()
    logs = search.logs
    results: list[LogExport] = []
    used: set[str] = set()
    for log in logs:
        target = out_dir
        if len(logs) > 1:
            name = log.name
            suffix = 2
            while name in used:  # two bags of the same name in different folders
                name, suffix = f"{log.name}_{suffix}", suffix + 1
            used.add(name)
            target = out_dir / name
        try:
            results.append(export_log(log, topics, target, start_ns=start_ns, end_ns=end_ns))
        except LogReadError as err:
            errors.append(str(err))
    return results, errors
