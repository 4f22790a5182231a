"""The cell's per-candidate truth: the executed candidate's row is its own physics, every row is a
distribution, and logging it changes no draw of the cell."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pickeval.config import loads_config
from pickeval.schemas.outcomes import Outcome
from pickeval.sim.cell import PickCell, Scene
from pickeval.sim.config import CellConfig

SCENES = 8


def _run(*, candidate_truth: bool, policy: str = "random") -> list[Scene]:
    cfg = replace(CellConfig(cell_id="cell-t", seed=3), policy=policy, candidate_truth=candidate_truth)  # type: ignore[arg-type]
    return list(PickCell(cfg, render_colour=False).run(SCENES))


def test_the_executed_candidates_row_is_exactly_its_physics() -> None:
    picked = [s for s in _run(candidate_truth=True) if s.executed is not None]
    assert len(picked) == SCENES
    for scene in picked:
        assert scene.candidate_truth is not None and scene.physics is not None and scene.executed is not None
        row = scene.candidate_truth.probabilities[scene.executed.index]
        assert row.tolist() == [scene.physics.probabilities[o] for o in Outcome]  # bit for bit
        assert scene.candidate_truth.p_success[scene.executed.index] == scene.physics.p_success


def test_every_candidate_has_a_distribution_and_they_differ() -> None:
    scenes = _run(candidate_truth=True)
    for scene in scenes:
        assert scene.candidate_truth is not None
        probabilities = scene.candidate_truth.probabilities
        assert probabilities.shape == (len(scene.candidates), len(Outcome))
        assert np.all(np.isfinite(probabilities)) and np.all(probabilities >= 0)
        assert probabilities.sum(axis=1) == pytest.approx(np.ones(len(scene.candidates)), abs=1e-9)
    # Counterfactuals, not copies of the executed pick: candidates of a scene differ in their odds.
    assert any(np.ptp(s.candidate_truth.p_success) > 0.05 for s in scenes if s.candidate_truth is not None)


def test_logging_the_truth_changes_no_draw_of_the_cell() -> None:
    def log(scenes: list[Scene]) -> list[tuple[object, ...]]:
        return [
            (
                s.stamp_ns,
                [c.score for c in s.candidates],
                s.executed.index if s.executed else None,
                s.outcome,
                s.lifted_uids,
                s.physics.p_success if s.physics else None,
            )
            for s in scenes
        ]

    with_truth, without = _run(candidate_truth=True), _run(candidate_truth=False)
    assert log(with_truth) == log(without)
    assert all(s.candidate_truth is None for s in without)


def test_the_truth_is_off_by_default_and_a_config_key() -> None:
    assert CellConfig().candidate_truth is False
    assert loads_config(CellConfig, "candidate_truth = true\n", origin="cell.toml").candidate_truth is True
