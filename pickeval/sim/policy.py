"""A picker from outside the cell: the `ScenePolicy` protocol and the `SceneView` it chooses from.

The cell's own policies (`pickeval.sim.picker.choose`) rank by the candidates' scores. Any other
picker, such as a trained model (`pickeval.loop`), is a `ScenePolicy` handed to `PickCell`: per scene
it gets the scene as the cell logs it (images, segments, camera, gripper, candidates), never the hidden
truth, and returns the candidate to execute with the probability it chose it by, or None for no pick.
Only a policy that declares ``reads_truth`` (the oracle, which is the truth by definition) gets the
cell's per-candidate outcome distribution. Its random draws come from a stream of their own, so a
seed presents it the same totes and first scene as any other policy of that seed.

A no pick is the cell's one way to decline: the scene is logged with its candidates and no attempt,
the tote stays as it was, and the next scene captures it again (until the tote's exchange after
``scenes_per_tote`` scenes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import numpy as np

    from pickeval.schemas.camera import Intrinsics
    from pickeval.sim.candidate_truth import CandidateTruth
    from pickeval.sim.picker import Candidate, Choice

__all__ = ["ScenePolicy", "SceneView"]


@dataclass(frozen=True)
class SceneView:
    """One scene as the cell logs it, for a policy to choose from."""

    index: int  # the scene's number in the run
    rgb: np.ndarray  # HxWx3 uint8; zeros when the cell runs without colour
    depth_mm: np.ndarray  # HxW uint16, 0 = invalid
    instances: np.ndarray  # HxW uint16 observed instance ids, 0 = background
    segment_ids: np.ndarray  # observed instance id per segment
    segment_class: np.ndarray  # semantic class per segment
    segment_confidence: np.ndarray  # per segment
    camera: Intrinsics
    cups: tuple[tuple[float, float], ...]  # the gripper's cup positions (m), as PickAttempt logs them
    cup_radius_m: float
    candidates: tuple[Candidate, ...]  # in proposal order: candidates[i].index == i
    truth: CandidateTruth | None = None  # the cell's truth: only for a policy that reads_truth


class ScenePolicy(Protocol):
    """Chooses the candidate the cell executes."""

    @property
    def name(self) -> str:
        """The policy as the log names it (``PickAttempt.policy``), e.g. ``model:shallow``."""
        ...

    @property
    def reads_truth(self) -> bool:
        """True for the oracle only: the view then carries the cell's per-candidate truth."""
        ...

    def choose(self, view: SceneView, rng: np.random.Generator) -> Choice | None:
        """The candidate to execute and its propensity, or None for no pick; draws from ``rng`` only."""
        ...
