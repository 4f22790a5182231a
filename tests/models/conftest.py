"""Session fixtures: one simulated lake (built once), a split and a trained shallow model on it.

Test modules outside this folder import them (``from tests.models.conftest import ...``); `shared`
keeps it one lake and one model per session.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.evaluate.runs.run import EvaluationOptions, EvaluationRun, evaluate_models
from pickeval.lake import Lake
from pickeval.models import ShallowConfig, train_shallow
from pickeval.splits import make_split
from tests.models._lake import COPIED, build_lake, copy_lake, shared

if TYPE_CHECKING:
    from pathlib import Path

# Less patience keeps training quick on the small lake; the defaults are meant for real lakes.
FAST = ShallowConfig(early_stopping_rounds=20, n_estimators=300, learning_rate=0.1)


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

    def make() -> Path:
        lake = copy_lake(sim_lake, tmp_path_factory.mktemp("evaluated") / "lake", tables=(*COPIED, "splits"))
        _RUNS[str(lake)] = evaluate_models(
            lake, [shallow_checkpoint, "oracle"], options=EvaluationOptions(n_replicates=200)
        )
        return lake

    lake = shared("evaluated", make)
    return lake, _RUNS[str(lake)]


_RUNS: dict[str, EvaluationRun] = {}
