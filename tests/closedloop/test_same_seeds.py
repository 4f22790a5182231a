"""Same seeds: a closed-loop run of seed S is shown the totes and the first scene of the logging run of
seed S; the policies' own draws come from their own stream, so epsilon 0 is the standard policy."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from pickeval.loop import ModelPolicy
from pickeval.sim.cell import PickCell
from pickeval.sim.config import CellConfig

if TYPE_CHECKING:
    from pickeval.sim.cell import Scene
    from pickeval.sim.policy import ScenePolicy

SCENES = 10
CONFIG = CellConfig(cell_id="cell-s", seed=21)


def _run(policy: str = "standard", *, model: ScenePolicy | None = None, epsilon: float = 0.1) -> list[Scene]:
    cfg = replace(CONFIG, policy=policy, policy_epsilon=epsilon)  # type: ignore[arg-type]
    return list(PickCell(cfg, render_colour=False, policy=model).run(SCENES))


def _log(scenes: list[Scene]) -> list[tuple[object, ...]]:
    return [
        (
            s.stamp_ns,
            s.tote_id,
            [(c.pixel_u, c.pixel_v, c.cup_mask, c.score) for c in s.candidates],
            s.executed.index if s.executed else None,
            s.outcome,
            s.lifted_uids,
            s.propensity,
        )
        for s in scenes
    ]


def test_epsilon_zero_is_the_standard_policys_log() -> None:
    standard, greedy = _run("standard"), _run("epsilon-greedy", epsilon=0.0)
    assert _log(greedy) == _log(standard)
    assert {s.policy for s in greedy} == {"epsilon-greedy"}


def test_the_picker_as_a_model_is_the_standard_policy() -> None:
    standard, loop = _run("standard"), _run(model=ModelPolicy("picker"))
    assert _log(loop) == _log(standard)
    assert {s.policy for s in loop} == {"model:picker"}


def test_a_closed_loop_run_is_shown_the_logging_runs_first_scene() -> None:
    logging = _run("random")
    oracle = _run(model=ModelPolicy("oracle"))  # another choice from the first pick on
    first, again = logging[0], oracle[0]
    assert again.stamp_ns == first.stamp_ns and again.tote_id == first.tote_id
    assert again.candidates == first.candidates
    np.testing.assert_array_equal(again.depth_mm, first.depth_mm)
    np.testing.assert_array_equal(again.segmentation.instances, first.segmentation.instances)
    assert [s.executed.index for s in oracle if s.executed] != [
        s.executed.index for s in logging if s.executed
    ]


def test_the_oracle_executes_each_scenes_truly_best_candidate() -> None:
    cfg = replace(CONFIG, candidate_truth=True)
    scenes = list(PickCell(cfg, render_colour=False, policy=ModelPolicy("oracle")).run(SCENES))
    for scene in scenes:
        assert scene.executed is not None and scene.candidate_truth is not None
        assert scene.executed.index == int(np.argmax(scene.candidate_truth.p_success))
        assert scene.propensity == 1.0
