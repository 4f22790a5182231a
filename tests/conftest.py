"""Session fixtures of the whole suite: one simulated lake (built once), a split and a trained shallow
model on it, and one evaluated copy; `shared` keeps it one lake and one model per test run, however
many xdist workers run it (`tests.support.once`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.evaluate.run import EvaluationOptions, EvaluationRun, evaluate_models
from pickeval.lake import Lake
from pickeval.models import train_shallow
from pickeval.splits import make_split
from tests.support.lake_root import lake_root
from tests.support.model_lake import COPIED, FAST, build_lake, copy_lake, shared
from tests.support.once import run_folder, use_run_folder
from tests.support.promised import pytest_make_collect_report, pytest_runtest_makereport
from tests.support.s3 import s3_env, s3_server
from tests.support.workers import pytest_collection_modifyitems

# CI fails a missing promise; xdist's workers get their groups; one S3 server for the run; lakes
# on local disk and on S3
__all__ = [
    "lake_root",
    "pytest_collection_modifyitems",
    "pytest_make_collect_report",
    "pytest_runtest_makereport",
    "s3_env",
    "s3_server",
]

if TYPE_CHECKING:
    from pathlib import Path


@pytest.fixture(scope="session", autouse=True)
def _built_once_per_run(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Before any session fixture builds: `shared` builds go to the run's folder, seen by every worker."""
    use_run_folder(run_folder(tmp_path_factory))


@pytest.fixture(scope="session")
def sim_lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The base lake with the split ``default``; tests that change a lake use ``lake_copy``."""

    def make() -> Path:
        lake = build_lake(tmp_path_factory.mktemp("simulated"))
        make_split(Lake(lake), name="default")
        return lake

    return shared("lake", make)


@pytest.fixture(scope="session")
def shallow_checkpoint(sim_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    def make() -> Path:
        out = tmp_path_factory.mktemp("checkpoints") / "shallow"
        train_shallow(sim_lake, split="default", out=out, config=FAST)
        return out

    return shared("shallow", make)


@pytest.fixture
def lake_copy(sim_lake: Path, tmp_path: Path) -> Path:
    """A private copy of the base lake (without scene images), split and all."""
    return copy_lake(sim_lake, tmp_path / "lake", tables=(*COPIED, "splits"))


@pytest.fixture(scope="session")
def evaluated_lake(
    sim_lake: Path, shallow_checkpoint: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, EvaluationRun]:
    """A copy of the base lake with predictions of shallow, picker and oracle and one stored run."""

    def make() -> tuple[Path, EvaluationRun]:
        lake = copy_lake(sim_lake, tmp_path_factory.mktemp("evaluated") / "lake", tables=(*COPIED, "splits"))
        options = EvaluationOptions(n_replicates=200)
        return lake, evaluate_models(lake, [shallow_checkpoint, "oracle"], options=options)

    return shared("evaluated", make)
