"""The engineered picker: candidate picks on visible segments, from the observation only.

Per segment the picker takes up to ``candidates_per_segment`` points: the segment's most interior point
(the maximum of its distance transform) and further interior points drawn at random. For each point it
estimates the surface normal from the observed depth (the approach is its opposite), aligns the gripper's
wrist axis with the segment's principal axis, and activates the cups whose footprint lies inside the
segment; a point where no cup fits is not proposed, nor one with less than half the cups of the
segment's best point. Its hand-made score::

    score = 0.35 * cups_on / n_cups + 0.25 * exp(-ring_rms / 2 mm) + 0.2 * height / max_height
          + 0.1 * confidence + 0.1 * interior - 0.3 * (1 - valid_depth_share)

less ``AVOID_PENALTY`` on an item that just failed, is what the deployed cell ranks by.

`choose` executes one candidate by the cell's policy and returns the probability with which the policy
chose it among the K candidates (its propensity, logged for off-policy evaluation):

- ``standard``: the best score (the first in proposal order on a tie); propensity 1 (deterministic).
- ``random`` and its alias ``uniform``: a uniformly drawn candidate; propensity 1/K.
- ``epsilon-greedy``: with probability epsilon a uniformly drawn candidate, else the best score (ties
  as ``standard``); propensity ``(1 - epsilon) * [best] + epsilon / K``.
- ``softmax``: candidate i with weight ``exp(score_i / temperature)``; propensity its normalised weight.

The exploring policies rank by the score as logged (float32), so the propensities can be recomputed
exactly from the ``candidates`` table. Every draw comes from the picker's random stream: a seed
reproduces a log.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from pickeval.errors import ConfigError
from pickeval.schemas.gripper import cup_pixels, cup_radius_pixels
from pickeval.sim.config import POLICIES
from pickeval.sim.pixels import sample_nearest

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.sim.config import CameraConfig, GripperConfig
    from pickeval.sim.sensors import Segmentation

RING_SAMPLES = 16
AVOID_RADIUS_PX = 12.0
AVOID_PENALTY = 0.4
MAX_TILT_RAD = float(np.radians(25.0))
NORMAL_SCALE_PX = 3.7  # smoothing of the depth before normals (two 9 px box passes): half a cup radius


@dataclass(frozen=True)
class Candidate:
    """One pick proposal, in the terms of ``PickCandidate.msg``."""

    index: int
    target_instance_id: int
    pixel_u: float
    pixel_v: float
    point: tuple[float, float, float]  # camera frame, m
    approach: tuple[float, float, float]  # unit, camera frame
    wrist_rotation: float
    cup_mask: int
    score: float


def _limit_tilt(approach: np.ndarray, max_tilt: float) -> np.ndarray:
    """Clamp the approach to within ``max_tilt`` of the optical axis (the arm's reach and wrist limit)."""
    lateral = float(np.hypot(approach[0], approach[1]))
    tilt = np.arctan2(lateral, approach[2])
    if tilt <= max_tilt or lateral == 0:
        return approach
    scale = np.sin(max_tilt) / lateral
    return np.array([approach[0] * scale, approach[1] * scale, np.cos(max_tilt)])


def _smooth(image: np.ndarray) -> np.ndarray:
    """Two passes of a 9 px box filter: close to a Gaussian of ``NORMAL_SCALE_PX``, at far less cost."""
    once = cv2.boxFilter(image, -1, (9, 9), borderType=cv2.BORDER_REPLICATE)
    return np.asarray(cv2.boxFilter(once, -1, (9, 9), borderType=cv2.BORDER_REPLICATE), dtype=np.float32)


def _gradient(smooth: np.ndarray, u: int, v: int, metres_per_pixel: float) -> tuple[float, float]:
    """Central differences over 2 px of the smoothed depth: ``(dz/dX, dz/dY)`` at one pixel."""
    h, w = smooth.shape
    u0, u1 = max(u - 2, 0), min(u + 2, w - 1)
    v0, v1 = max(v - 2, 0), min(v + 2, h - 1)
    gx = (smooth[v, u1] - smooth[v, u0]) / max(u1 - u0, 1) / metres_per_pixel
    gy = (smooth[v1, u] - smooth[v0, u]) / max(v1 - v0, 1) / metres_per_pixel
    return float(gx), float(gy)


def _ring_rms(depth: np.ndarray, ok: np.ndarray) -> float:
    """RMS over cups of the depth spread on each cup's ring (valid samples only; 1 cm if none count)."""
    counts = ok.sum(axis=1)
    use = counts > 3
    if not use.any():
        return 0.01
    d, o, n = depth[use], ok[use], counts[use]
    mean = (d * o).sum(axis=1) / n
    var = (((d - mean[:, None]) ** 2) * o).sum(axis=1) / n
    return float(np.sqrt(var.mean()))


def propose(
    depth_mm: np.ndarray,
    segmentation: Segmentation,
    camera: CameraConfig,
    gripper: GripperConfig,
    rng: np.random.Generator,
    *,
    per_segment: int,
    avoid: Sequence[tuple[float, float]] = (),
) -> list[Candidate]:
    """All candidates of one scene, indexed in proposal order.

    ``avoid`` lists pixels of recent failed picks: candidates on a segment that comes within
    ``AVOID_RADIUS_PX`` of one lose ``AVOID_PENALTY`` of score, as a deployed picker does not retry the
    same item over and over.
    """
    instances = segmentation.instances
    depth = depth_mm.astype(np.float32) * np.float32(1e-3)
    valid = depth_mm > 0
    # Normalised convolution: smooth the valid depth and fill holes from valid neighbours.
    weight = _smooth(valid.astype(np.float32))
    smooth = _smooth(np.where(valid, depth, 0).astype(np.float32)) / np.maximum(weight, np.float32(1e-3))
    smooth[weight < 1e-3] = 0.0
    cup_xy = np.asarray(gripper.cups, dtype=np.float64)
    n_cups = cup_xy.shape[0]
    valid_floor = depth[valid]
    # The floor is the far end of the valid depth; a strided sample estimates the percentile as well.
    floor = float(np.percentile(valid_floor[::7], 99)) if valid_floor.size else camera.floor_distance_m
    max_height = 0.25
    angles = np.linspace(0, 2 * np.pi, RING_SAMPLES, endpoint=False)
    out: list[Candidate] = []
    # One pass over the labelled pixels instead of one full-image scan per segment.
    all_v, all_u = np.nonzero(instances)
    labels = instances[all_v, all_u]
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], segmentation.segment_ids, side="left")
    ends = np.searchsorted(labels[order], segmentation.segment_ids, side="right")
    for k, seg_id in enumerate(segmentation.segment_ids):
        idx = order[bounds[k] : ends[k]]
        if idx.size == 0:
            continue
        ys, xs = all_v[idx], all_u[idx]
        y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
        box = instances[y0:y1, x0:x1] == seg_id
        sub = np.pad(box.astype(np.uint8), 1)
        dist = cv2.distanceTransform(sub, cv2.DIST_L2, 3)[1:-1, 1:-1]
        # Principal axis of the segment for the wrist rotation.
        m = cv2.moments(sub, binaryImage=True)
        axis = 0.5 * np.arctan2(2 * m["mu11"], m["mu20"] - m["mu02"]) if m["m00"] > 0 else 0.0
        peak = np.unravel_index(int(np.argmax(dist)), dist.shape)
        points = [(peak[1] + x0, peak[0] + y0)]
        inner_v, inner_u = np.nonzero(dist >= max(2.0, 0.4 * dist.max()))
        if inner_v.size and per_segment > 1:
            picks = rng.choice(inner_v.size, size=min(per_segment - 1, inner_v.size), replace=False)
            points += [(int(inner_u[i]) + x0, int(inner_v[i]) + y0) for i in picks]
        retried = any(
            x0 - AVOID_RADIUS_PX <= au < x1 + AVOID_RADIUS_PX
            and y0 - AVOID_RADIUS_PX <= av < y1 + AVOID_RADIUS_PX
            and np.hypot(xs - au, ys - av).min() < AVOID_RADIUS_PX
            for au, av in avoid
        )
        seg_valid = float(valid[y0:y1, x0:x1][box].mean())
        proposals: list[Candidate] = []
        for pu, pv in points:
            z = float(smooth[pv, pu])
            if z <= 0:
                continue
            # Outward normal of the surface z(X, Y) is (dz/dX, dz/dY, -1); the approach goes into it.
            gx, gy = _gradient(smooth, pu, pv, z / camera.fx)
            approach = np.array([-gx, -gy, 1.0])
            approach /= np.linalg.norm(approach)
            approach = _limit_tilt(approach, MAX_TILT_RAD)
            rotation = float(axis + (np.pi / 2 if rng.random() < 0.2 else 0.0))
            cu, cv_ = cup_pixels(pu, pv, z, rotation, cup_xy[:, 0], cup_xy[:, 1], fx=camera.fx, fy=camera.fy)
            r_px = cup_radius_pixels(gripper.cup_radius_m, z, fx=camera.fx)
            ring_u = cu[:, None] + r_px * np.cos(angles)[None, :]
            ring_v = cv_[:, None] + r_px * np.sin(angles)[None, :]
            on_seg = (sample_nearest(instances, ring_u, ring_v) == seg_id).all(axis=1) & (
                sample_nearest(instances, cu, cv_) == seg_id
            )
            if not on_seg.any():
                continue  # no cup fits on the segment here: not a feasible pick
            active = np.flatnonzero(on_seg)
            ring_d = sample_nearest(depth, ring_u[active], ring_v[active])
            ring_ok = sample_nearest(valid, ring_u[active], ring_v[active])
            ring_rms = _ring_rms(ring_d, ring_ok)
            height = max(floor - z, 0.0)
            interior = float(dist[pv - y0, pu - x0] / max(dist.max(), 1.0))
            score = (
                0.35 * active.size / n_cups
                + 0.25 * np.exp(-ring_rms / 0.002)
                + 0.2 * min(height / max_height, 1.0)
                + 0.1 * float(segmentation.segment_confidence[k])
                + 0.1 * interior
                - 0.3 * (1.0 - seg_valid)
            )
            if retried:
                score -= AVOID_PENALTY
            point = ((pu - camera.cx) * z / camera.fx, (pv - camera.cy) * z / camera.fy, z)
            proposals.append(
                Candidate(
                    index=-1,
                    target_instance_id=int(seg_id),
                    pixel_u=float(pu),
                    pixel_v=float(pv),
                    point=point,
                    approach=(float(approach[0]), float(approach[1]), float(approach[2])),
                    wrist_rotation=rotation,
                    cup_mask=int(sum(1 << int(i) for i in active)),
                    score=float(score),
                )
            )
        # A deployed picker prunes grasps that use far fewer cups than the item allows.
        most = max((c.cup_mask.bit_count() for c in proposals), default=0)
        for c in proposals:
            if 2 * c.cup_mask.bit_count() >= most:
                out.append(replace(c, index=len(out)))
    return out


@dataclass(frozen=True)
class Choice:
    """The executed candidate and the probability with which the policy chose it."""

    candidate: Candidate
    propensity: float


def policy_probabilities(
    scores: np.ndarray, policy: str, *, epsilon: float, temperature: float
) -> np.ndarray:
    """The probability of each candidate under a policy, from the scores as logged."""
    k = scores.size
    if policy == "standard":
        return np.asarray(np.eye(k)[int(np.argmax(scores))], dtype=np.float64)
    if policy in ("random", "uniform"):
        return np.full(k, 1.0 / k)
    if policy == "epsilon-greedy":
        probabilities = np.full(k, epsilon / k)
        probabilities[int(np.argmax(scores))] += 1.0 - epsilon
        return probabilities
    if policy == "softmax":
        weights = np.exp((scores - scores.max()) / temperature)  # shifted: no overflow, same ratios
        return np.asarray(weights / weights.sum(), dtype=np.float64)
    msg = f"policy {policy!r} is not a policy of the cell; choose one of {', '.join(POLICIES)}"
    raise ConfigError(msg)


def choose(
    candidates: list[Candidate],
    policy: str,
    rng: np.random.Generator,
    *,
    epsilon: float = 0.1,
    temperature: float = 0.1,
) -> Choice | None:
    """The candidate a policy executes, with its propensity (see the module's notes); None without any.

    ``standard`` draws nothing and ``random`` one integer, as before propensities were logged, so their
    logs of a seed stay the same.
    """
    if not candidates:
        return None
    k = len(candidates)
    if policy == "standard":
        return Choice(max(candidates, key=lambda c: c.score), 1.0)
    if policy in ("random", "uniform"):
        return Choice(candidates[int(rng.integers(k))], 1.0 / k)
    logged = np.array([c.score for c in candidates], dtype=np.float32).astype(np.float64)
    probabilities = policy_probabilities(logged, policy, epsilon=epsilon, temperature=temperature)
    if policy == "epsilon-greedy":
        explore = rng.random() < epsilon
        index = int(rng.integers(k)) if explore else int(np.argmax(logged))
    else:
        cumulative = np.cumsum(probabilities)
        index = min(int(np.searchsorted(cumulative, rng.random() * cumulative[-1], side="right")), k - 1)
    return Choice(candidates[index], min(float(probabilities[index]), 1.0))
