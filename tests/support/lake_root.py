"""One test, two lakes: on local disk and on S3 (moto's server on loopback, `tests.support.s3`).

A test that takes the fixture `lake_root` runs twice, ``[local]`` and ``[s3]``; the S3 case carries
the ``skipif`` of every S3 test (its reason names moto), so it joins xdist's ``moto`` group and, in
CI, fails instead of skipping when moto is missing. `LakeRoot` gives the test its lake's path and the
few object operations a hostile test needs on either store (list, read, damage, copy), so that the
test body is one for both; readers outside pickeval (polars ``scan_delta`` and delta-rs) read each
table with the storage options pickeval passes.
"""

from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import polars as pl
import pytest
from deltalake import DeltaTable

from pickeval.lake import storage, transaction
from tests.support.lock import HOLDER, lock_held_elsewhere
from tests.support.s3 import MOTO_MISSING, S3Env, moto_available

if TYPE_CHECKING:
    from collections.abc import Iterator

    import pyarrow.fs as pafs

__all__ = ["HOLDER", "LAKE_ROOTS", "WAIT_S", "LakeRoot", "lake_root"]

WAIT_S = 1.0
"""How long a transaction on S3 waits for another writer's note in `LakeRoot.held_elsewhere`."""

LAKE_ROOTS = [
    pytest.param("local", id="local"),
    pytest.param("s3", id="s3", marks=pytest.mark.skipif(not moto_available(), reason=MOTO_MISSING)),
]
"""The two stores every lake-facing hostile test runs on."""


@dataclass(frozen=True)
class LakeRoot:
    """Where this test's lake lives (``lake`` does not exist until a writer creates it)."""

    kind: str
    """``local`` or ``s3``"""
    lake: Path
    """``<tmp>/lakes/lake``, or ``Path("s3://<bucket>/lakes/lake")`` (``s3:/<bucket>/lakes/lake``,
    `pickeval.lake.storage`): one level below a folder of the test's own, as a path that climbs out
    of its table would go"""
    scratch: Path
    """A local folder of the test's own, for logs and copies (``tmp_path``)"""
    s3: S3Env | None = None

    @property
    def remote(self) -> bool:
        return self.s3 is not None

    @property
    def arg(self) -> str:
        """The lake as a command line gives it: ``--lake ARG``."""
        return storage.uri(self.lake)

    def at(self, name: str) -> Path:
        """Another lake path beside this test's lake, on the same store."""
        return self.lake.with_name(name)

    def files(self, below: Path | None = None) -> list[Path]:
        """Every file (object) under ``below`` (default: the lake), sorted."""
        return sorted(storage.list_files(below or self.lake, recursive=True))

    def bucket_files(self) -> list[Path]:
        """On S3, every object of the test's bucket; locally, every file of the scratch folder."""
        if self.s3 is None:
            return sorted(p for p in self.scratch.rglob("*") if p.is_file())
        return self.files(Path(self.s3.uri()))

    def contents(self) -> dict[str, bytes]:
        """Every file of the lake and its bytes, by its path relative to the lake."""
        return {str(p.relative_to(self.lake)): storage.read_bytes(p) for p in self.files()}

    def read_bytes(self, path: Path) -> bytes:
        return storage.read_bytes(path)

    def write_bytes(self, path: Path, data: bytes) -> None:
        """Put ``data`` at ``path`` in place (damage, as a disk error or a careless hand would)."""
        if storage.is_remote(path):
            storage.write_bytes(path, data)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)

    def copy(self, path: Path, to: Path) -> None:
        self.write_bytes(to, self.read_bytes(path))

    def filesystem(self) -> tuple[pafs.FileSystem, str]:
        """pyarrow's filesystem of the lake and the lake's path in it (readers without pickeval)."""
        return storage.location(self.lake)

    def outside_rows(self, table: str) -> int:
        """Rows of ``table`` as polars and delta-rs read its Delta table, without pickeval (both
        agree); 0 before the table's first commit."""
        uri, options = storage.uri(self.lake / table), storage.delta_options(self.lake / table)
        if not DeltaTable.is_deltatable(uri, storage_options=options):
            return 0
        by_polars = int(pl.scan_delta(uri, storage_options=options).select(pl.len()).collect().item())
        by_delta = DeltaTable(uri, storage_options=options).to_pyarrow_dataset().count_rows()
        assert by_polars == by_delta, table
        return by_polars

    @contextlib.contextmanager
    def held_elsewhere(self, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
        """Another run writes the lake for the body of the ``with`` (as ``HOLDER``): on local disk a
        child process holds its lock; on S3 a live writer of another machine holds its pending note
        (`pickeval.lake.transaction`), which a transaction waits for only `WAIT_S` here."""
        if self.s3 is None:
            with lock_held_elsewhere(self.lake):
                yield
            return
        note = {
            "app_id": HOLDER,
            "token": "elsewhere",
            "expires": time.time() + 3600,
            "host": "another-machine",
            "pid": 1,
        }
        pending = self.lake / transaction.PENDING_FILE
        assert storage.put_if_absent(pending, json.dumps(note).encode())
        try:
            with monkeypatch.context() as patch:
                patch.setattr(transaction, "WAIT_S", WAIT_S)
                yield
        finally:
            storage.remove(pending)

    def outside_column(self, table: str, column: str) -> list[object]:
        """``column`` of ``table`` as polars reads the Delta table (partition values from its log)."""
        uri, options = storage.uri(self.lake / table), storage.delta_options(self.lake / table)
        frame = pl.scan_delta(uri, storage_options=options).select(column).collect()
        return list(frame[column].to_list())


@pytest.fixture(params=LAKE_ROOTS)
def lake_root(request: pytest.FixtureRequest, tmp_path: Path) -> LakeRoot:
    """This test's lake, on local disk and (a second run) on S3 (see the module docstring)."""
    if request.param == "local":
        return LakeRoot("local", tmp_path / "lakes" / "lake", tmp_path)
    s3_env: S3Env = request.getfixturevalue("s3_env")
    return LakeRoot("s3", Path(s3_env.uri("lakes", "lake")), tmp_path, s3_env)
