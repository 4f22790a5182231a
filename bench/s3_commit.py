"""What one source's commit costs on a lake on S3 against one on local disk, in one run.

    python bench/s3_commit.py                 # 8 sources of 4 scenes, each lake
    python bench/s3_commit.py --sources 20

The S3 lake lives on ``moto_server`` (the ``moto[server]`` package) on loopback, started here on a
free port: no network, so the figure counts the requests a commit makes (the pending note, the
snapshot, each table's Delta commit, the manifest) at loopback latency, not a region's. Each source
is read by `ingest_source` as an ingest's worker reads it (on S3: its part files uploaded, their add
actions returned) and committed by one `LakeCommitter`; only the commit is timed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pyarrow.fs as pafs

from pickeval.ingest.commit import LakeCommitter
from pickeval.ingest.pipeline import ingest_source, source_name
from pickeval.ingest.results import SourceTask
from pickeval.ingest.topic_map import default_topic_map
from pickeval.lake import Lake
from pickeval.lake.layout import STAGING
from pickeval.logs.formats import search_logs
from pickeval.schemas.images import AUTO
from pickeval.sim.config import load_cell_config
from pickeval.sim.fleet import fleet_configs, simulate

BUCKET = "bench-lake"


def _moto(port: int) -> subprocess.Popen[bytes]:
    command = shutil.which("moto_server", path=str(Path(sys.executable).parent)) or "moto_server"
    server = subprocess.Popen(
        [command, "-H", "127.0.0.1", "-p", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/moto-api/", timeout=2):
                return server
        except OSError:
            time.sleep(0.2)
    server.terminate()
    raise SystemExit("moto_server did not start")


def _commit_times(lake: Path, logs: list[Path], scratch: Path) -> list[float]:
    committer = LakeCommitter(Lake(lake, create=True).path)
    remote = lake if str(lake).startswith("s3:") else None
    times = []
    for i, log in enumerate(logs):
        staging = scratch / f"source-{i}" / STAGING
        task = SourceTask(
            i, (log,), source_name((log,)), staging, default_topic_map(), AUTO, frozenset(), lake=remote
        )
        result = ingest_source(task)
        started = time.perf_counter()
        committer.commit(result)
        times.append(time.perf_counter() - started)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sources", type=int, default=8)
    parser.add_argument("--scenes", type=int, default=4)
    args = parser.parse_args()
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = int(probe.getsockname()[1])
    endpoint = f"http://127.0.0.1:{port}"
    os.environ.update(
        {
            "AWS_ENDPOINT_URL": endpoint,
            "AWS_ACCESS_KEY_ID": "bench",
            "AWS_SECRET_ACCESS_KEY": "bench",
            "AWS_REGION": "us-east-1",
            "AWS_EC2_METADATA_DISABLED": "true",
        }
    )
    server = _moto(port)
    try:
        s3 = pafs.S3FileSystem(
            endpoint_override=f"127.0.0.1:{port}",
            scheme="http",
            region="us-east-1",
            allow_bucket_creation=True,
        )
        s3.create_dir(BUCKET)
        with tempfile.TemporaryDirectory(prefix="pickeval-s3-bench-") as folder:
            root = Path(folder)
            cells = fleet_configs([load_cell_config("item-cell.toml")], cells=args.sources)
            simulate(cells, root / "logs", scenes=args.scenes)
            logs = search_logs([root / "logs"]).logs
            print(f"{len(logs)} sources of {args.scenes} scenes; load {os.getloadavg()[0]:.1f}")
            for name, lake in (
                ("local disk", root / "lake"),
                ("S3 (moto, loopback)", Path(f"s3://{BUCKET}/lake")),
            ):
                times = _commit_times(lake, logs, root / "scratch")
                print(
                    f"{name:>20}: one source's commit median {statistics.median(times) * 1000:.0f} ms, "
                    f"max {max(times) * 1000:.0f} ms"
                )
    finally:
        server.terminate()
        server.wait(timeout=10)


if __name__ == "__main__":
    main()
