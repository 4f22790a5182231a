"""Report fixtures: the evaluated base lake (picker, shallow, oracle in one run) and a lake with a
second shallow model, evaluated as four models in one run."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import pytest

from pickeval.evaluate import EvaluationOptions, evaluate_models
from pickeval.models import train_shallow
from tests.support.model_lake import COPIED, FAST, copy_lake, shared

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["four_model_lake"]


@pytest.fixture(scope="session")
def four_model_lake(
    sim_lake: Path,
    shallow_checkpoint: Path,
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, list[Path | str]]:
    """A lake copy with a run of picker (baseline), shallow, oracle and a second shallow model."""

    def make() -> Path:
        root = tmp_path_factory.mktemp("four-models")
        lake = copy_lake(sim_lake, root / "lake", tables=(*COPIED, "splits"))
        train_shallow(
            lake, split="default", out=root / "shallow-fast", config=replace(FAST, learning_rate=0.3)
        )
        models: list[Path | str] = [shallow_checkpoint, "oracle", root / "shallow-fast"]
        evaluate_models(lake, models, options=EvaluationOptions(n_replicates=100))
        return lake

    lake = shared("four-models", make)
    return lake, [shallow_checkpoint, "oracle", lake.parent / "shallow-fast"]
