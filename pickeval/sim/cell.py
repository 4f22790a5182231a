"""A synthetic pick cell running as a sequence of scenes.

Each scene: render the tote, capture RGB, depth and the segmentation, propose candidates, execute one
by the policy, let the physics decide, then change the tote: the lifted items leave it, a dropped item
lands elsewhere in it, a refill tops it up when it is nearly empty, and after ``scenes_per_tote`` scenes
the tote leaves with its residual items and a full one arrives, under a new tote id. Time advances by
the cycle time within working shifts, with idle gaps and tote exchanges.
"""

from __future__ import annotations

import hashlib
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.errors import SimError
from pickeval.schemas.outcomes import Outcome
from pickeval.sim.candidate_truth import CandidateTruth, candidate_truth, pose_of
from pickeval.sim.catalogue import Catalogue
from pickeval.sim.physics import PickPhysics, benign, evaluate_pick, sample_outcome
from pickeval.sim.picker import Candidate, Choice, choose, propose
from pickeval.sim.policy import SceneView
from pickeval.sim.sensors import Segmentation, render_depth, render_rgb, segment, skip_rgb
from pickeval.sim.tote import Tote, ToteGeometry, ToteRender

if TYPE_CHECKING:
    from collections.abc import Iterator

    from pickeval.sim.catalogue import Item
    from pickeval.sim.config import CellConfig
    from pickeval.sim.policy import ScenePolicy

NS = 1_000_000_000
DAY_NS = 86_400 * NS


@dataclass
class Scene:
    """Everything one scene produces: the observation, the attempt and the hidden truth."""

    index: int
    stamp_ns: int  # capture stamp
    rgb: np.ndarray
    depth_mm: np.ndarray
    segmentation: Segmentation
    candidates: list[Candidate]
    executed: Candidate | None
    propensity: float  # the policy's probability of executing `executed` among `candidates`; nan: none
    attempt_id: int
    attempt_ns: int
    outcome_ns: int
    outcome: Outcome | None
    lifted_uids: list[int]
    lifted_instance_ids: list[int]
    physics: PickPhysics | None
    p_success_benign: float  # the same attempt on the target made harmless (`physics.benign`); nan: none
    target: Item | None  # the target item, with its hidden properties (its pose may change after the pick)
    com_pick_distance_m: float  # from the pick point to the target's centre of mass at the pick; nan: none
    target_uid: int
    refilled: bool
    items_in_tote: int
    tote_id: str  # the tote presented at the station, as a cell's barcode reader would name it
    policy: str = ""  # the policy that chose, as PickAttempt logs it: the config's, or a ScenePolicy's name
    candidate_truth: CandidateTruth | None = None  # every candidate's outcome distribution, when logged


class Clock:
    """Stamps that advance by the cycle time within shifts, with idle gaps."""

    def __init__(self, config: CellConfig, rng: np.random.Generator) -> None:
        self._cfg = config.schedule
        self._rng = rng
        self.now = self._into_shift(config.schedule.start_ns)

    def _into_shift(self, t: int) -> int:
        day = t - t % DAY_NS
        start = day + int(self._cfg.shift_start_hour * 3600 * NS)
        end = day + int(self._cfg.shift_end_hour * 3600 * NS)
        if t < start:
            return start
        if t >= end:
            return start + DAY_NS
        return t

    def advance(self, seconds: float) -> int:
        self.now = self._into_shift(self.now + int(seconds * NS))
        return self.now

    def cycle(self) -> int:
        cfg = self._cfg
        step = max(1.0, cfg.cycle_time_s + self._rng.normal(0.0, cfg.cycle_jitter_s))
        if self._rng.random() < cfg.idle_gap_probability:
            step += float(self._rng.exponential(cfg.idle_gap_mean_s))
        return self.advance(step)


class PickCell:
    """One cell: ``for scene in cell.run(n)`` yields scenes in time order; same config, same scenes.

    ``policy`` replaces the configured policy by a picker from outside the cell (`ScenePolicy`, e.g. a
    model: `pickeval.loop`). Random streams: items, sensors, the candidates' proposals, physics, clock,
    and one for the policy's own draws (epsilon-greedy, softmax, a `ScenePolicy`), so that every policy
    run with one seed is shown the same totes and the same first scene. ``random`` keeps drawing from
    the proposals' stream, as before the policy stream existed, so its logs of a seed stay the same.
    """

    def __init__(
        self, config: CellConfig, *, render_colour: bool = True, policy: ScenePolicy | None = None
    ) -> None:
        # Without colour the cell runs about a third faster; the picker and the physics never look at it,
        # and the sensor stream is advanced as if it had rendered, so every other output is the same.
        self.config = config
        self.render_colour = render_colour
        self.policy = policy
        root = np.random.SeedSequence([config.seed, _cell_entropy(config.cell_id)])
        streams = root.spawn(6)  # the first five are those of spawn(5): older seeds draw what they drew
        (
            self._rng_items,
            self._rng_sensors,
            self._rng_picker,
            self._rng_physics,
            self._rng_clock,
            self._rng_policy,
        ) = (np.random.default_rng(s) for s in streams)
        self.catalogue = Catalogue(
            config.catalogue.mix, variant=config.catalogue.variant, rng=self._rng_items
        )
        self.tote = Tote(ToteGeometry.from_config(config.tote, config.camera), config.camera)
        self.clock = Clock(config, self._rng_clock)
        self._attempt_id = first_attempt_id(config.seed) - 1
        self._failed_at: deque[tuple[float, float]] = deque(maxlen=6)
        self._scenes_in_tote = 0
        self._totes = 1  # totes this cell has presented, the current one included
        for _ in range(config.tote.initial_items):
            self.tote.drop(self.catalogue.draw(), self._rng_items)

    def _fill(self, count: int) -> None:
        for _ in range(count):
            self.tote.drop(self.catalogue.draw(), self._rng_items)
        self.clock.advance(self.config.schedule.refill_gap_s)

    def run(self, scenes: int) -> Iterator[Scene]:
        for index in range(scenes):
            yield self.step(index)

    def step(self, index: int) -> Scene:
        cfg = self.config
        refilled = False
        self._scenes_in_tote += 1
        if self._scenes_in_tote > cfg.tote.scenes_per_tote:
            # Tote exchange: the residual items (often the hard ones) leave with the old tote.
            self.tote.clear()
            self._fill(cfg.tote.initial_items)
            self._scenes_in_tote = 1
            self._totes += 1
            self._failed_at.clear()
            refilled = True
        elif len(self.tote.items) < cfg.tote.min_items:
            self._fill(cfg.tote.refill_items)
            refilled = True
        stamp = self.clock.cycle()
        truth = self.tote.render()
        items = self.tote.items_by_uid()
        seen = np.flatnonzero(np.bincount(np.clip(truth.top_uid, 0, None).ravel()))
        visible = [items[int(u)] for u in seen if u > 0]
        if self.render_colour:
            rgb = render_rgb(truth, visible, cfg.camera, cfg.noise, self._rng_sensors)
        else:
            skip_rgb(self._rng_sensors)
            rgb = np.zeros((cfg.camera.height, cfg.camera.width, 3), dtype=np.uint8)
        depth = render_depth(truth, visible, cfg.camera, cfg.noise, self._rng_sensors)
        seg = segment(truth, visible, cfg.noise, self._rng_sensors)
        candidates = propose(
            depth,
            seg,
            cfg.camera,
            cfg.gripper,
            self._rng_picker,
            per_segment=cfg.candidates_per_segment,
            avoid=list(self._failed_at),
        )
        targets = [_target_uid(seg, truth, c.target_instance_id) for c in candidates]
        truth_of: CandidateTruth | None = None
        if cfg.candidate_truth or (self.policy is not None and self.policy.reads_truth):
            truth_of = candidate_truth(
                candidates,
                targets,
                truth=truth,
                items=items,
                camera=cfg.camera,
                gripper=cfg.gripper,
                physics_rng=self._rng_physics,
            )
        choice, policy_name = self._choose(index, candidates, rgb, depth, seg, truth_of)
        executed = choice.candidate if choice is not None else None
        self._attempt_id += 1
        attempt_ns = stamp + int(self._rng_clock.uniform(0.25, 0.45) * NS)  # planning latency
        outcome: Outcome | None = None
        lifted: list[int] = []
        physics: PickPhysics | None = None
        target: Item | None = None
        p_benign = float("nan")
        com_distance = float("nan")
        target_uid = 0
        duration = 0.0
        if executed is not None:
            found = targets[executed.index]
            if found is None:
                msg = f"scene {index}: candidate {executed.index} lies on a segment that covers no item"
                raise SimError(msg)
            target_uid = found
            target = items[target_uid]
            pose = pose_of(executed, len(cfg.gripper.cups))
            physics = evaluate_pick(
                truth, items, target_uid, pose, camera=cfg.camera, gripper=cfg.gripper, rng=self._rng_physics
            )
            p_benign = evaluate_pick(
                truth,
                {**items, target_uid: benign(target)},
                target_uid,
                pose,
                camera=cfg.camera,
                gripper=cfg.gripper,
                rng=None,
                variation=np.array(physics.variation),
            ).p_success
            com_u, com_v = target.com_pixel(cfg.camera.metres_per_pixel)
            com_distance = float(
                np.hypot(com_u - executed.pixel_u, com_v - executed.pixel_v) * cfg.camera.metres_per_pixel
            )
            outcome, lifted = sample_outcome(physics, self._rng_physics)
            duration = float(self._rng_clock.uniform(2.5, 4.0) if outcome is not Outcome.NO_PICK else 1.5)
            self._apply(outcome, target_uid, lifted)
            if outcome is not Outcome.SUCCESS:
                self._failed_at.append((executed.pixel_u, executed.pixel_v))
        outcome_ns = attempt_ns + int(duration * NS)
        return Scene(
            index=index,
            stamp_ns=stamp,
            rgb=rgb,
            depth_mm=depth,
            segmentation=seg,
            candidates=candidates,
            executed=executed,
            propensity=choice.propensity if choice is not None else float("nan"),
            attempt_id=self._attempt_id,
            attempt_ns=attempt_ns,
            outcome_ns=outcome_ns,
            outcome=outcome,
            lifted_uids=lifted,
            lifted_instance_ids=_instance_ids(seg, truth, lifted),
            physics=physics,
            p_success_benign=p_benign,
            target=target,
            com_pick_distance_m=com_distance,
            target_uid=target_uid,
            refilled=refilled,
            items_in_tote=len(items),
            tote_id=tote_id(cfg.cell_id, self._totes),
            policy=policy_name,
            candidate_truth=truth_of if cfg.candidate_truth else None,
        )

    def _choose(
        self,
        index: int,
        candidates: list[Candidate],
        rgb: np.ndarray,
        depth: np.ndarray,
        seg: Segmentation,
        truth_of: CandidateTruth | None,
    ) -> tuple[Choice | None, str]:
        """The executed candidate by the configured policy or the `ScenePolicy`, and the policy's name."""
        cfg = self.config
        if self.policy is None:
            # random draws from the proposals' stream as it always did; the exploring ones from their own.
            rng = self._rng_picker if cfg.policy in ("random", "uniform") else self._rng_policy
            choice = choose(
                candidates, cfg.policy, rng, epsilon=cfg.policy_epsilon, temperature=cfg.policy_temperature
            )
            return choice, cfg.policy
        truth_seen = truth_of if self.policy.reads_truth else None
        view = _view(index, rgb, depth, seg, candidates, cfg, truth_seen)
        choice = self.policy.choose(view, self._rng_policy)
        name = self.policy.name
        if choice is None:
            return None, name
        chosen = choice.candidate
        if not (0 <= chosen.index < len(candidates) and candidates[chosen.index] == chosen):
            msg = f"policy {name}: scene {index}: it chose a candidate that is not one of the scene's"
            raise SimError(msg)
        if not 0.0 < choice.propensity <= 1.0:
            msg = f"policy {name}: scene {index}: propensity {choice.propensity!r} is not in (0, 1]"
            raise SimError(msg)
        return choice, name

    def _apply(self, outcome: Outcome, target: int, lifted: list[int]) -> None:
        """Change the tote after an attempt."""
        if outcome is Outcome.DROP_IN_TOTE:
            dropped = self.tote.remove({target})
            for item in dropped:
                self.tote.drop(item, self._rng_items, tries=1)
        elif outcome is Outcome.NO_PICK:
            self._nudge(target)
        else:
            self.tote.remove(set(lifted))

    def _nudge(self, uid: int) -> None:
        # A failed suction attempt pushes the item a little.
        self.tote.nudge(uid, float(self._rng_items.normal(0, 2.0)), float(self._rng_items.normal(0, 2.0)))


def scene_view(scene: Scene, config: CellConfig, *, truth: CandidateTruth | None = None) -> SceneView:
    """``scene`` as a `ScenePolicy` is shown it (e.g. to ask what a model would have chosen in a scene
    another policy picked in); ``truth`` only for a policy that reads it."""
    return _view(scene.index, scene.rgb, scene.depth_mm, scene.segmentation, scene.candidates, config, truth)


def _view(
    index: int,
    rgb: np.ndarray,
    depth: np.ndarray,
    seg: Segmentation,
    candidates: list[Candidate],
    config: CellConfig,
    truth: CandidateTruth | None,
) -> SceneView:
    return SceneView(
        index=index,
        rgb=rgb,
        depth_mm=depth,
        instances=seg.instances,
        segment_ids=seg.segment_ids,
        segment_class=seg.segment_class,
        segment_confidence=seg.segment_confidence,
        camera=config.camera.intrinsics,
        cups=config.gripper.cups,
        cup_radius_m=config.gripper.cup_radius_m,
        candidates=tuple(candidates),
        truth=truth,
    )


ATTEMPTS_PER_RUN = 2**32
"""The size of a seed's block of attempt ids (``first_attempt_id``): a run counts up to one less."""


def first_attempt_id(seed: int) -> int:
    """The first attempt id of a run of ``seed``: the seed (modulo 2**31) in the high 32 bits.

    PickAttempt's ``attempt_id`` is unique per cell, and the lake keys a pick by ``(cell_id,
    attempt_id)``: runs of one cell with different seeds are different picks, so their ids must differ,
    or a model trained on one run's lake is refused on another's as if it had seen its picks. The same
    seed draws the same scenes, so it keeps the same ids (and that overlap is refused). Seed 0 counts
    from 1 as before; the ids come from no random stream, so every scene stays as it was drawn."""
    return (seed % 2**31) * ATTEMPTS_PER_RUN + 1


def tote_id(cell_id: str, number: int) -> str:
    """The id of the ``number``-th tote (from 1) a cell presents: unique across cells, and drawn from no
    random stream, so giving totes ids leaves every scene as it was."""
    return f"{cell_id}-T{number:05d}"


def _cell_entropy(cell_id: str) -> int:
    """The whole cell id as 128 bits of seed entropy, so ids sharing a prefix (``item-cell``,
    ``item-cell-1``) draw different scenes from the same ``seed``."""
    return int.from_bytes(hashlib.blake2b(cell_id.encode(), digest_size=16).digest(), "little")


def _target_uid(seg: Segmentation, truth: ToteRender, instance_id: int) -> int | None:
    """The item a pick on segment ``instance_id`` targets: of the items behind the segment (several
    for a merged one), the one with the largest footprint; None where the segment covers none."""
    found = np.flatnonzero(seg.segment_ids == instance_id)
    uids = seg.true_uids[int(found[0])] if found.size else []
    if not uids:
        return None
    return max(uids, key=lambda u: truth.footprint_px.get(u, 0))


def _instance_ids(seg: Segmentation, truth: ToteRender, uids: list[int]) -> list[int]:
    """Observed instance ids of the lifted items (items hidden from view have none)."""
    out = []
    for uid in uids:
        for k, members in enumerate(seg.true_uids):
            if uid in members:
                out.append(int(seg.segment_ids[k]))
                break
    return out
