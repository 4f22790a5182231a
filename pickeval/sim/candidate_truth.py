"""The cell's per-candidate truth: the outcome distribution every candidate of a scene would have met.

Each candidate is evaluated by the same physics as the executed pick (`pickeval.sim.physics`), on the
tote as it was when the scene was captured, with the vacuum variation that the physics' random stream
would have drawn had that candidate been executed (a copy of the stream, so no draw of the cell moves).
The executed candidate's row is therefore exactly its ``SimTruth.p_success`` and outcome distribution;
the others are the counterfactuals an off-policy estimate needs for an exact one-step truth. Never an
observation of the cell and never a model input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.schemas.gripper import active_cups
from pickeval.schemas.outcomes import Outcome
from pickeval.sim.physics import GripperPose, evaluate_pick

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.sim.catalogue import Item
    from pickeval.sim.config import CameraConfig, GripperConfig
    from pickeval.sim.picker import Candidate
    from pickeval.sim.tote import ToteRender

__all__ = ["CandidateTruth", "candidate_truth", "pose_of", "replay"]


@dataclass(frozen=True)
class CandidateTruth:
    """``probabilities[i, o]``: candidate ``i`` (proposal order) meets outcome ``o`` (`Outcome` order);
    a row of NaN where the candidate's segment covers no item (nothing to evaluate)."""

    probabilities: np.ndarray  # (K, len(Outcome)) float64

    def of(self, outcome: Outcome) -> np.ndarray:
        """The probability of ``outcome`` for every candidate."""
        return np.asarray(self.probabilities[:, int(outcome)])

    @property
    def p_success(self) -> np.ndarray:
        return self.of(Outcome.SUCCESS)


def pose_of(candidate: Candidate, n_cups: int) -> GripperPose:
    """The candidate as the physics executes it."""
    return GripperPose(
        pixel_u=candidate.pixel_u,
        pixel_v=candidate.pixel_v,
        wrist_rotation=candidate.wrist_rotation,
        approach=candidate.approach,
        active=active_cups(candidate.cup_mask, n_cups),
    )


def replay(rng: np.random.Generator) -> np.random.Generator:
    """An independent copy of ``rng`` at its current state: it draws what ``rng`` would draw next."""
    copy = np.random.Generator(type(rng.bit_generator)())
    copy.bit_generator.state = rng.bit_generator.state
    return copy


def candidate_truth(
    candidates: Sequence[Candidate],
    targets: Sequence[int | None],
    *,
    truth: ToteRender,
    items: dict[int, Item],
    camera: CameraConfig,
    gripper: GripperConfig,
    physics_rng: np.random.Generator,
) -> CandidateTruth:
    """The outcome distribution of each candidate (``targets[i]``: the uid of candidate ``i``'s target
    item, None where its segment covers none), each evaluated with a replay of ``physics_rng`` as the
    cell leaves it just before it evaluates the executed pick; ``physics_rng`` itself draws nothing."""
    out = np.full((len(candidates), len(Outcome)), np.nan)
    n_cups = len(gripper.cups)
    for i, (candidate, target) in enumerate(zip(candidates, targets, strict=True)):
        if target is None:
            continue
        physics = evaluate_pick(
            truth,
            items,
            target,
            pose_of(candidate, n_cups),
            camera=camera,
            gripper=gripper,
            rng=replay(physics_rng),
        )
        out[i] = [physics.probabilities[o] for o in Outcome]
    return CandidateTruth(out)
