"""A real S3 API on loopback for the tests: ``moto_server`` (the ``moto[server]`` package), one per run.

moto's in-process mock patches botocore only, so pyarrow's and delta-rs's S3 clients (C++ and Rust)
need a server. The session fixture `s3_server` (registered by the suite's conftest) starts
``moto_server -H 127.0.0.1 -p PORT`` on a free port once per test run. A module that uses it marks
itself ``skipif(not moto_available(), reason=MOTO_MISSING)``: a reason that names moto, so CI, which
promises it, fails instead of skipping (`tests.support.promised`), and the module joins xdist's
``moto`` group (`tests.support.workers`): one worker runs them all against one server. `s3_env` gives
each test a bucket of its own and an environment that points every S3 client at the server, with
dummy credentials and no instance-metadata lookups: nothing but 127.0.0.1 is contacted.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow.fs as pafs
import pytest

from pickeval.lake import storage

if TYPE_CHECKING:
    from collections.abc import Iterator

__all__ = [
    "MOTO_MISSING",
    "S3Env",
    "S3Server",
    "moto_available",
    "moto_server_path",
    "s3_env",
    "s3_server",
    "upload_tree",
]

START_S = 60
MOTO_MISSING = "moto is not installed (pip install 'moto[server]')"
"""The skip reason of every test that needs the server (it names moto: CI fails it instead)."""


def moto_server_path() -> str | None:
    """The ``moto_server`` command: beside this Python first (a virtual environment), then on PATH."""
    beside = Path(sys.executable).with_name("moto_server")
    if beside.is_file():
        return str(beside)
    return shutil.which("moto_server")


def moto_available() -> bool:
    return moto_server_path() is not None


@dataclass(frozen=True)
class S3Server:
    endpoint: str
    """``http://127.0.0.1:PORT``"""

    def env(self) -> dict[str, str]:
        """What points pyarrow, delta-rs, polars and boto at this server only."""
        return {
            "AWS_ENDPOINT_URL": self.endpoint,
            "AWS_ENDPOINT_URL_S3": self.endpoint,
            "AWS_ACCESS_KEY_ID": "testing",
            "AWS_SECRET_ACCESS_KEY": "testing",
            "AWS_REGION": "us-east-1",
            "AWS_DEFAULT_REGION": "us-east-1",
            "AWS_ALLOW_HTTP": "true",
            "AWS_EC2_METADATA_DISABLED": "true",
        }


@dataclass(frozen=True)
class S3Env:
    server: S3Server
    bucket: str

    def uri(self, *parts: str) -> str:
        """``s3://<bucket>/<parts...>``"""
        return "/".join([f"s3://{self.bucket}", *parts])


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _wait_up(endpoint: str, process: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + START_S
    while time.monotonic() < deadline:
        if process.poll() is not None:
            msg = f"moto_server exited with {process.returncode} before it answered on {endpoint}"
            raise RuntimeError(msg)
        try:
            with urllib.request.urlopen(f"{endpoint}/moto-api/", timeout=2):
                return
        except (urllib.error.URLError, OSError):
            time.sleep(0.2)
    msg = f"moto_server did not answer on {endpoint} within {START_S} s"
    raise RuntimeError(msg)


@pytest.fixture(scope="session")
def s3_server() -> Iterator[S3Server]:
    """One moto server on loopback for the run (see the module docstring); stopped by its pid."""
    command = moto_server_path()
    if command is None:
        pytest.skip(MOTO_MISSING)
    port = _free_port()
    endpoint = f"http://127.0.0.1:{port}"
    process = subprocess.Popen(
        [command, "-H", "127.0.0.1", "-p", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "AWS_EC2_METADATA_DISABLED": "true"},
    )
    try:
        _wait_up(endpoint, process)
        yield S3Server(endpoint)
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _create_bucket(server: S3Server, bucket: str) -> None:
    host = server.endpoint.removeprefix("http://")
    s3 = pafs.S3FileSystem(
        endpoint_override=host,
        scheme="http",
        region="us-east-1",
        access_key="testing",
        secret_key="testing",
        allow_bucket_creation=True,
    )
    s3.create_dir(bucket)


def upload_tree(folder: Path, uri: str) -> None:
    """Copy the files of the local ``folder`` to ``uri`` (``s3://bucket/prefix``) as they are, one
    object each (`storage.upload`: no folder markers), through the test's environment (`s3_env`)."""
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        storage.upload(path, Path(uri) / path.relative_to(folder))


@pytest.fixture
def s3_env(s3_server: S3Server, monkeypatch: pytest.MonkeyPatch) -> S3Env:
    """A new bucket on the run's server, and this test's environment pointed at it."""
    for key, value in s3_server.env().items():
        monkeypatch.setenv(key, value)
    for key in ("AWS_PROFILE", "AWS_SESSION_TOKEN", "AWS_S3_LOCKING_PROVIDER"):
        monkeypatch.delenv(key, raising=False)
    bucket = f"lake-{uuid.uuid4().hex[:10]}"
    _create_bucket(s3_server, bucket)
    return S3Env(s3_server, bucket)
