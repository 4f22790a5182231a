"""Smaller seeds: a corpus log cut to its first few messages per topic, its structure kept.

A fuzzed input costs what reading it costs, and reading is per message: the corpus's ``example.bag``
(8,647 messages) reads in 350 ms, its ``wbag_0.mcap`` (1,246) in 50 ms, while a log of a few messages a
topic reads in 1-2 ms. The mutations that reach a reader's branches are those of its records' framing,
headers, schemas, indexes and compression, not those of the thousandth message of a topic. So a seed
with more than KEEP messages on a topic is written again, by the same library that reads it, with its
first KEEP messages a topic and everything else it has: every schema and channel (connection), its
compression, chunking, index, metadata and attachments (MCAP), its connection headers (ROS 1). The
full file stays a seed where it is already small; a metadata.yaml with more than KEEP topics keeps its
first KEEP topics, every other key as it was.
"""

from __future__ import annotations

import io
from collections import Counter
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pathlib import Path

KEEP = 4


def reduce_mcap(src: Path, dst: Path, keep: int = KEEP) -> bool:
    """Writes ``src`` cut to ``keep`` messages a channel into ``dst``; False (nothing written) when
    ``src`` has no more than that or mcap cannot read it whole (a damaged seed is kept as it is)."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    try:
        with src.open("rb") as f:
            reader = make_reader(f)
            header = reader.get_header()
            summary = reader.get_summary()
            messages = [(c.id, m) for _, c, m in reader.iter_messages(log_time_order=False)]
            metadata = list(reader.iter_metadata())
            attachments = list(reader.iter_attachments())
    except Exception:  # a corpus file mcap refuses is a seed as it is
        return False
    per_channel = Counter(cid for cid, _ in messages)
    if summary is None or not per_channel or max(per_channel.values()) <= keep:
        return False
    chunks = list(summary.chunk_indexes)
    compression = CompressionType.NONE
    if chunks and chunks[0].compression:
        compression = CompressionType[chunks[0].compression.upper()]
    chunk_size = max((c.uncompressed_size for c in chunks), default=1 << 20)
    out = io.BytesIO()
    # an eighth of the original chunk: a cut of a chunked file keeps several chunks
    chunked = bool(chunks)
    writer = Writer(out, chunk_size=max(chunk_size // 8, 256), compression=compression, use_chunking=chunked)
    writer.start(profile=header.profile, library=header.library)
    schemas = {s.id: writer.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()}
    channel_ids = {
        c.id: writer.register_channel(
            c.topic, c.message_encoding, schemas.get(c.schema_id, 0), {**c.metadata}
        )
        for c in summary.channels.values()
    }
    kept: Counter[int] = Counter()
    for cid, m in messages:
        if kept[cid] < keep:
            kept[cid] += 1
            writer.add_message(channel_ids[cid], m.log_time, m.data, m.publish_time, m.sequence)
    for meta in metadata:
        writer.add_metadata(meta.name, dict(meta.metadata))
    for a in attachments:
        writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
    writer.finish()
    dst.write_bytes(out.getvalue())
    return True


def reduce_ros1(src: Path, dst: Path, keep: int = KEEP) -> bool:
    """As :func:`reduce_mcap` for a ROS 1 bag (rosbags writes it with the first chunk's compression)."""
    from rosbags.rosbag1 import Reader, Writer

    from pickeval.logs.ros1_stream import chunk_compressions

    try:
        with Reader(src) as reader:
            counts = Counter(c.id for c in reader.connections for _ in range(c.msgcount))
            if not counts or max(counts.values()) <= keep:
                return False
            names = chunk_compressions(src, [c.pos for c in reader.chunk_infos[:1]]) - {"none"}
            dst.unlink(missing_ok=True)
            writer = Writer(dst)
            if names:  # before the writer opens the bag
                writer.set_compression(Writer.CompressionFormat[names.pop().upper()])
            with writer:
                ids: dict[int, Any] = {}
                for c in reader.connections:
                    ext = c.ext
                    ids[c.id] = writer.add_connection(
                        c.topic,
                        c.msgtype,
                        msgdef=c.msgdef.data if hasattr(c.msgdef, "data") else c.msgdef,
                        md5sum=c.digest,
                        callerid=getattr(ext, "callerid", None),
                        latching=getattr(ext, "latching", None),
                    )
                kept: Counter[int] = Counter()
                for c, timestamp, data in reader.messages():
                    if kept[c.id] < keep:
                        kept[c.id] += 1
                        writer.write(ids[c.id], timestamp, data)
    except Exception:  # a bag rosbags refuses is a seed as it is
        dst.unlink(missing_ok=True)
        return False
    return True


def reduce_metadata(src: Path, dst: Path, keep: int = KEEP) -> bool:
    """A metadata.yaml with its first ``keep`` topics (round-tripped: every other key, and the
    layout, as they were); False when it has no more or does not parse."""
    from ruamel.yaml import YAML

    yaml = YAML()
    try:
        document = yaml.load(src.read_text(encoding="utf-8"))
        topics = document["rosbag2_bagfile_information"]["topics_with_message_count"]
    except Exception:  # an unparsable seed is a seed as it is
        return False
    if not isinstance(topics, list) or len(topics) <= keep:
        return False
    del topics[keep:]
    out = io.StringIO()
    yaml.dump(document, out)
    dst.write_text(out.getvalue(), encoding="utf-8")
    return True


REDUCERS = {"mcap": reduce_mcap, "ros1": reduce_ros1, "metadata": reduce_metadata}
