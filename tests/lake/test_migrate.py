"""A format-4 lake (``manifest.parquet`` as its commit record) is refused with the migration command,
and `pickeval lake migrate` makes it a Delta lake that reads the same rows, rewriting no data file."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import FormatVersionError
from pickeval.lake import Lake
from pickeval.lake.layout import MANIFEST_FILE, Partition, part_name
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.migrate import FORMAT4_MANIFEST
from pickeval.lake.parquet import table_layout, write_atomic
from pickeval.schemas.lake import MANIFEST, file_schema, with_format_version

if TYPE_CHECKING:
    from pathlib import Path


def _format4_lake(root: Path) -> Path:
    """Two sources' scenes as a format-4 ingest left them: ``aa`` committed, ``bb`` killed before its
    manifest row (a leftover), and the manifest written as format 4 wrote it."""
    for source in ("aa", "bb"):
        rows = pa.Table.from_pylist(
            [{"scene_id": f"{source}-1", "stamp": 0, "stamp_ns": 0, "source_id": source}],
            schema=file_schema("scenes"),
        )
        path = Partition("c1", "2026-03-02").path(root, "scenes") / part_name(source)
        write_atomic(rows, path, table_layout("scenes"))
    entry = ManifestEntry("aa", "/logs/a.mcap", 1, "mcap", "ok", {"rows": {"scenes": 1}})
    pq.write_table(
        pa.Table.from_pylist([entry.row()], schema=with_format_version(MANIFEST)), root / MANIFEST_FILE
    )
    return root


def _data_files(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in (root / "scenes").rglob("*.parquet")}


def test_a_format4_lake_is_refused_then_migrated_without_rewriting_its_files(tmp_path: Path) -> None:
    lake = _format4_lake(tmp_path / "lake")
    with pytest.raises(FormatVersionError) as err:
        Lake.open(lake).table("scenes")
    assert "a lake of format 4 (manifest.parquet)" in str(err.value)
    assert "convert it in place with `pickeval lake migrate --lake LAKE`" in str(err.value)
    before = _data_files(lake)
    result = CliRunner().invoke(app, ["lake", "migrate", "--lake", str(lake)])
    assert result.exit_code == 0, result.output
    assert "scenes: 1 files committed" in result.output
    assert "1 files of uncommitted sources left out" in result.output
    assert _data_files(lake) == before  # not one data file rewritten
    store = Lake.open(lake)
    assert store.table("scenes", columns=["scene_id"])["scene_id"].to_pylist() == ["aa-1"]
    assert store.committed_sources() == {"aa"} and store.version == 0
    assert (lake / FORMAT4_MANIFEST).is_file() and not (lake / MANIFEST_FILE).exists()
    again = CliRunner().invoke(app, ["lake", "migrate", "--lake", str(lake)])
    assert again.exit_code == 0 and "already lake format 5" in again.output
