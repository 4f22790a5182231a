"""The Ray engine on a real two-node cluster on this machine: it joins the cluster (`RAY_ADDRESS`,
``--ray-address``) instead of starting an instance, its tasks run on both nodes with the pickeval of
the driver shipped to them, and an ingest and a features run there give the rows of one process:
on local disk, and with the logs and the lake on S3 (no path shared between the nodes). The lake of
one process is made once for the module.

The nodes are ``ray start --block`` processes of this module's own (a head and a second node with a
temp dir of its own), stopped by their pids in the fixture's teardown, whatever the tests did: a
plain ``ray stop`` would stop every Ray node of the machine, other runs' included. Their environment
has no ``PYTHONPATH`` and their working folder holds no pickeval, so a task can only import the
installed pickeval or the one the driver ships.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pytest

from pickeval import engine
from pickeval.engine import RAY_ADDRESS, RAY_NODE_NEEDS, package_dir, ray_available
from pickeval.errors import EngineError
from pickeval.features.registry import FEATURES_SCHEMA
from pickeval.lake import Lake, storage
from pickeval.sim.config import load_cell_config
from pickeval.sim.fleet import fleet_configs, simulate
from tests.support.s3 import MOTO_MISSING, S3Env, moto_available, upload_tree

if TYPE_CHECKING:
    from collections.abc import Iterator

    from pickeval.engine import Progress

pytestmark = [
    pytest.mark.slow,
    pytest.mark.xdist_group("ray"),
    pytest.mark.skipif(not ray_available(), reason="Ray is not installed (pip install 'pickeval[ray]')"),
]

REPO = Path(__file__).resolve().parents[1]
START_S = 180  # a node comes up in 10-20 s on a quiet machine; a loaded one may need much longer
STOP_S = 30


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _node_env() -> dict[str, str]:
    """This environment without what would let a node's workers import the checkout."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", RAY_ADDRESS)}


class Cluster:
    """A head and a second node, each a ``ray start --block`` process of its own temp dir."""

    def __init__(self, base: Path, *, env: dict[str, str] | None = None) -> None:
        self.base = base
        self.env = env or {}  # what the nodes' workers need beside this environment (an S3 server)
        self.address = f"127.0.0.1:{_free_port()}"
        self.nodes: list[subprocess.Popen[bytes]] = []
        self.temp_dirs = [base / "head", base / "node"]

    def start(self) -> None:
        # The `ray` script of this interpreter's environment, else the first on PATH.
        ray = shutil.which("ray", path=str(Path(sys.executable).parent)) or shutil.which("ray") or "ray"
        common = ["--num-cpus=1", "--block", "--disable-usage-stats"]
        head = [
            ray,
            "start",
            "--head",
            f"--port={self.address.rsplit(':', 1)[1]}",
            "--include-dashboard=false",
        ]
        second = [ray, "start", f"--address={self.address}"]
        for command, temp in zip((head, second), self.temp_dirs, strict=True):
            log = (self.base / f"{temp.name}.log").open("wb")
            self.nodes.append(
                subprocess.Popen(
                    [*command, *common, f"--temp-dir={temp}"],
                    cwd=self.base,
                    env={**_node_env(), **self.env},
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            )
            self._wait_up(temp)

    def _wait_up(self, temp: Path) -> None:
        # `ray start` writes the cluster's address into its temp dir once the node has registered.
        deadline = time.monotonic() + START_S
        while not (temp / "ray_current_cluster").exists():
            node = self.nodes[-1]
            if node.poll() is not None or time.monotonic() > deadline:
                tail = (self.base / f"{temp.name}.log").read_text(errors="replace")[-2000:]
                pytest.fail(f"the Ray node of {temp} did not come up (exit {node.poll()}): {tail}")
            time.sleep(0.5)

    def stop(self) -> None:
        """Stop the nodes this cluster started, by pid: SIGTERM lets `ray start --block` stop its
        own processes; one that does not end in time is killed with its session."""
        for node in reversed(self.nodes):
            if node.poll() is None:
                node.send_signal(signal.SIGTERM)
        for node in reversed(self.nodes):
            try:
                node.wait(timeout=STOP_S)
            except subprocess.TimeoutExpired:
                os.killpg(node.pid, signal.SIGKILL)
                node.wait(timeout=STOP_S)


@pytest.fixture(scope="module")
def cluster(request: pytest.FixtureRequest) -> Iterator[Cluster]:
    # The nodes' workers reach the run's S3 server (when moto is here) as the tests' processes do.
    s3 = request.getfixturevalue("s3_server").env() if moto_available() else {}
    # A short base path: Ray's unix sockets live under the temp dir, and a socket path has 107 bytes.
    base = Path(tempfile.mkdtemp(prefix="pkray-"))
    running = Cluster(base, env=s3)
    try:
        running.start()
        yield running
    finally:
        running.stop()
        shutil.rmtree(base, ignore_errors=True)


# Each driver is a process of its own: Ray's core worker can abort a process that joins a second
# time after a task of its first session failed (a check in its task manager).
_DRIVER = """
import json, sys, time
from pickeval import engine
from pickeval.errors import EngineError

def where(task, *, progress):
    import ray, pickeval
    time.sleep(1.0)  # long enough that the one CPU of the first node is busy when the next task comes
    return pickeval.__file__, ray.get_runtime_context().get_node_id()

def needs_what_no_node_has(task, *, progress):
    import pickeval_plugin_no_node_has

fn = {"where": where, "needs": needs_what_no_node_has}[sys.argv[1]]
try:  # 4 workers on a cluster of 2 CPUs: with num_cpus passed, Ray would refuse to join
    out = list(engine.run(fn, list(range(int(sys.argv[2]))), engine="ray", workers=4))
except EngineError as err:
    out = {"error": str(err)}
import ray
print(json.dumps({"out": out, "still_joined": ray.is_initialized()}))
"""


def _drive(cluster: Cluster, task: str, count: int, folder: Path) -> Any:
    """What a driver process that joins ``cluster`` by RAY_ADDRESS gets from ``count`` tasks; its
    functions are in its ``__main__``, which Ray ships by value, and its folder holds no pickeval
    (Ray puts the driver's folder on the workers' path)."""
    env = {**_node_env(), "PYTHONPATH": str(REPO), RAY_ADDRESS: cluster.address}
    done = subprocess.run(
        [sys.executable, "-c", _DRIVER, task, str(count)],
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["still_joined"] is False  # the driver left the cluster it joined
    return result["out"]


def test_tasks_join_the_cluster_run_on_both_nodes_and_import_the_shipped_pickeval(
    cluster: Cluster, tmp_path: Path
) -> None:
    found = _drive(cluster, "where", 4, tmp_path)
    files = [Path(file) for file, _ in found]
    assert len({node for _, node in found}) == 2
    assert all(package_dir() not in file.parents for file in files), files
    shipped = [t / "session_latest" / "runtime_resources" / "py_modules_files" for t in cluster.temp_dirs]
    assert all(any(root.resolve() in file.resolve().parents for root in shipped) for file in files), files


def test_a_node_without_a_dependency_is_one_engine_error_saying_what_each_node_needs(
    cluster: Cluster, tmp_path: Path
) -> None:
    out = _drive(cluster, "needs", 1, tmp_path)
    assert out == {"error": f"a Ray task could not import pickeval_plugin_no_node_has: {RAY_NODE_NEEDS}"}


def _where(task: int, *, progress: Progress) -> None:
    raise AssertionError("never runs: the address is refused before Ray starts")


def test_an_address_where_no_cluster_answers_is_one_engine_error_at_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv(RAY_ADDRESS, f"127.0.0.1:{_free_port()}")
    with pytest.raises(
        EngineError, match=r"RAY_ADDRESS=127\.0\.0\.1:\d+: cannot join the Ray cluster"
    ) as err:
        list(engine.run(_where, [0], engine="ray"))
    # Said by the check before ray.init: Ray alone would retry the dead port for minutes.
    assert "nothing answers at 127.0.0.1:" in str(err.value) and "\n" not in str(err.value)
    monkeypatch.setenv(RAY_ADDRESS, "head-without-port")
    with pytest.raises(EngineError, match=r"not host:port \(head:6379\) or ray://host:port"):
        list(engine.run(_where, [0], engine="ray"))


def _cli(*args: str, cwd: Path) -> None:
    env = {**_node_env(), "PYTHONPATH": str(REPO)}
    done = subprocess.run(
        [sys.executable, "-m", "pickeval.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]


def _rows(lake: Path | str, table: str) -> list[str]:
    """The rows of ``table`` in a stable order, without the times of the run that wrote them."""
    schema = FEATURES_SCHEMA if table == "features" else None
    rows = Lake(lake).table(table, schema=schema)
    kept = [name for name in rows.column_names if not name.endswith("_at")]
    # Nanosecond stamps as integers: Python's datetime holds microseconds only.
    columns = [c.cast(pa.int64()) if pa.types.is_timestamp(c.type) else c for c in rows.select(kept).columns]
    return sorted(repr(row) for row in pa.table(columns, names=kept).to_pylist())


TABLES = ("scenes", "scene_images", "segments", "candidates", "picks", "sim_truth", "features")
RAY_WORKERS = 2


@pytest.fixture(scope="module")
def one_process(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A fleet's logs and the lake that one local process makes of them (ingest, then features): what
    every run on the cluster is compared with, made once for the module."""
    root = tmp_path_factory.mktemp("ray-one-process")
    logs, here = root / "logs", root / "lake"
    simulate(fleet_configs([load_cell_config("item-cell.toml")], cells=2), logs, scenes=3)
    _cli("ingest", str(logs), "--lake", str(here), "--workers", "1", cwd=root)
    _cli("features", "--lake", str(here), "--workers", "1", "--no-crops", cwd=root)
    return logs, here


def _ray_options(cluster: Cluster) -> tuple[str, ...]:
    return ("--engine", "ray", "--ray-address", cluster.address, "--workers", str(RAY_WORKERS))


def test_ingest_and_features_on_the_cluster_give_the_rows_of_one_process(
    cluster: Cluster, one_process: tuple[Path, Path], tmp_path: Path
) -> None:
    logs, here = one_process
    there = tmp_path / "cluster"
    _cli("ingest", str(logs), "--lake", str(there), *_ray_options(cluster), cwd=tmp_path)
    _cli("features", "--lake", str(there), "--no-crops", *_ray_options(cluster), cwd=tmp_path)
    for table in TABLES:
        rows = _rows(there, table)
        assert rows, table
        assert rows == _rows(here, table), table


@pytest.mark.skipif(not moto_available(), reason=MOTO_MISSING)
def test_s3_logs_ingest_and_features_on_the_cluster_over_an_s3_lake_give_the_rows_of_one_process(
    cluster: Cluster, one_process: tuple[Path, Path], tmp_path: Path, s3_env: S3Env
) -> None:
    """Each ingest task fetches its log from S3, reads it on its node, uploads its part files to the
    lake and returns their add actions; each features task reads its scenes' rows and images from
    the S3 lake and uploads its files there; the driver commits both. No local path is shared
    between the tasks: the logs and the lake are on S3, every node has a temp dir of its own."""
    logs, here = one_process
    upload_tree(logs, s3_env.uri("logs"))
    there = s3_env.uri("lake")
    _cli("ingest", s3_env.uri("logs"), "--lake", there, *_ray_options(cluster), cwd=tmp_path)
    _cli("features", "--lake", there, "--no-crops", *_ray_options(cluster), cwd=tmp_path)
    for table in TABLES:
        rows = _rows(there, table)
        assert rows, table
        assert rows == _rows(here, table), table
    store = Lake(there)
    assert all(e.path.startswith(s3_env.uri("logs")) for e in store.manifest.entries)
    assert store.files("features") and all(storage.is_remote(p) for p in store.files("features"))
