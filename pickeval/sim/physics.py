r"""Suction physics of the synthetic cell: a pick's outcome from the true geometry and hidden properties.

The observation (noisy depth, eroded and merged segments) never enters here: the model reads the true
height map ``h(u, v)``, the true top-most item per pixel and every item's hidden mass ``m``, centre of mass,
porosity ``p``, wrap ``w`` (loose film), compliance ``c`` and fragility ``f``.

**Tool plane and stroke.** The gripper descends along the candidate's approach ``a``; its cups lie in the
tool plane through the pick point, ``h_tool_i = h_0 + (a_x dX_i + a_y dY_i) / a_z``, and cup ``i``'s
surface sits ``d_i = mean_ring(h) - h_tool_i`` off it. The tool stops when its first cup touches and
presses on by half the bellows stroke ``s``: ``d_i <- d_i - max_j d_j + s / 2``; a cup with ``d_i < -s``
never touches.

**Seal per cup** (after SuctionNet-1Billion and Dex-Net 3.0). The ring ``r ± 1 mm`` is sampled at 48
angles. With ``z_j`` the ring heights after removing their best-fit plane (the bellows lip tilts),
``fit = exp(-1e5 (1 - 0.75 c) mean((z_j - mean z)^2))`` (1 mm spread -> 0.90, 3 mm -> 0.41 for rigid
items); a ring that is not wholly on one item leaks, ``share = exp(-25 (1 - s_item))`` for the share
``s_item`` of ring samples on the majority item; a point inside the cup more than 5 mm above the ring
collides (seal 0); a lip tilted beyond 30 degrees against the approach does not seal.
``seal_i = fit * share * (1 - p)^2 * (1 - 0.7 w)`` (leak flow grows with the open area of a porous
material; the folds of loose film open channels under the lip).
The cup's force is ``F_i = F_cup * seal_i * e_i`` with ``e_i ~ LogNormal(0, 0.1)`` (vacuum variation).

**Lift and load.** Item ``j`` under sealed cups gets ``F_j = sum_i F_i``. It is held down by its weight and
by the share ``w_xj`` of every item ``x`` resting on it: ``L_j = g (m_j + 0.5 sum_x w_xj m_x)``.
It leaves the tote with probability ``P_j = sigmoid((F_j / L_j - 1) / 0.15)``.

**Torque.** About the force centroid ``c_j`` of the cups on ``j``, the centre of mass at distance ``d``
(direction ``e``) demands ``tau = m (g + a_t) d``; the cups resist with
``T = sum_i F_i (r + (1 - 0.5 c) |(x_i - c_j) . e|)`` (a soft item bends and peels off the outer cups
instead of carrying the moment across the array); ``torque_margin = 1 - tau / T``.

**Transport.** Carrying with acceleration ``a_t``, the force margin is ``F_T / (m_T (g + a_t)) - 1``.
The item holds with ``P_hold = sigmoid((q + 0.15) / 0.12)``, ``q = min(force margin, torque margin)``.
A drop happens early (back into the tote) with share ``e = sigmoid((0.3 - q_static) / 0.12)``, otherwise
in transport, where 60 % of drops land outside the tote (amnesty).

**Outcome distribution.** With ``A = P_T`` the target lifting, ``W = 1 - prod_(j != T)(1 - P_j)`` another item
under the cups lifting, and ``R = 1 - prod_x (1 - 0.1 w_xT^2)`` an item resting on the target riding along
(envelopes under an envelope or book also stick, with ``0.2 (0.2 + p_T) w``):
``no_pick = (1-A)(1-W)``, ``mispick = (1-A) W``, ``multipick = A W + A (1-W) R``; of the rest
``B = A (1-W)(1-R)``, drops are ``B (1-P_hold)`` (fragile items break in a drop with share ``f / 2``),
damage while held is ``B P_hold 0.25 f^2 mean(seal on T)`` (sealed cups pull thin walls in: blisters
crack, bags tear), and success the remainder. The code is sampled from this distribution, so no model
can reach AUC 1.

**What the hidden properties cost.** :func:`benign` makes the target airtight, unwrapped, robust, its
centre of mass at its footprint centre and no heavier than class and size suggest; the same attempt
(same cups, same force variation) on it gives ``p_success_benign``. Over many picks,
``sum(p_success_benign - p_success) / sum(1 - p_success)`` is the share of failures the hidden
properties cause (a third or more over long runs of the bundled cells, see
``tests/sim/test_outcome_ratios.py`` and ``bench/information_audit.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from pickeval.schemas.gripper import cup_pixels
from pickeval.schemas.outcomes import Outcome
from pickeval.sim.pixels import sample_nearest

if TYPE_CHECKING:
    from pickeval.sim.catalogue import Item
    from pickeval.sim.config import CameraConfig, GripperConfig
    from pickeval.sim.tote import ToteRender

G = 9.81
WRAP_LEAK = 0.7  # share of a cup's seal lost on wholly loose film: its folds open channels under the lip
DROP_BREAK = 0.5  # share of drops of a fragility-1 item that break it
CRUSH = 0.25  # chance that a held fragility-1 item is crushed or torn by fully sealed cups
PEEL = 0.5  # share of the cup array's lever arm a fully compliant item loses by bending
RING_ANGLES = 48
_ANGLES = np.linspace(0, 2 * np.pi, RING_ANGLES, endpoint=False)


def sigmoid(x: float) -> float:
    return float(1.0 / (1.0 + np.exp(-np.clip(x, -60.0, 60.0))))


@dataclass(frozen=True)
class GripperPose:
    """Where and how the gripper meets the tote: the executed candidate in the physics' terms."""

    pixel_u: float
    pixel_v: float
    wrist_rotation: float
    approach: tuple[float, float, float]  # unit, camera frame, into the surface
    active: np.ndarray  # indices of the activated cups


@dataclass(frozen=True)
class CupContact:
    """What one activated cup meets."""

    uid: int  # majority item under the ring (0 floor, -1 wall)
    seal: float  # in [0, 1]
    force: float  # N
    position: tuple[float, float]  # metric, camera-aligned, relative to the pick point
    contact: str  # why the seal is what it is: sealed, no_item, no_reach, collision, tilt


@dataclass(frozen=True)
class PickPhysics:
    """The physics of one attempt and the distribution it implies."""

    target: int
    cups: tuple[CupContact, ...]
    lift_force: float
    required_force: float
    force_margin: float
    torque_margin: float
    probabilities: dict[Outcome, float]
    contact_lift: dict[int, float]  # uid -> probability that the item leaves the tote
    riders: dict[int, float]  # uid -> probability of riding along on the target
    p_rider: float  # probability that some item resting on the target rides along (R)
    variation: tuple[float, ...]  # the force variation of each cup, to replay the attempt

    @property
    def p_success(self) -> float:
        return self.probabilities[Outcome.SUCCESS]


def _plane_residual(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, approach: tuple[float, float, float]
) -> tuple[float, float]:
    """Variance of heights ``z`` around their best-fit plane, and the plane's tilt against the approach."""
    design = np.column_stack([x, y, np.ones_like(x)])
    coef, *_ = np.linalg.lstsq(design, z, rcond=None)
    resid = z - design @ coef
    # Upward plane normal (-c0, -c1, 1) against the reversed approach (-ax, -ay, az) of the camera frame.
    ax, ay, az = approach
    cos_tilt = (ax * coef[0] + ay * coef[1] + az) / (
        np.hypot(np.hypot(coef[0], coef[1]), 1.0) * np.linalg.norm(approach)
    )
    return float(np.mean(resid**2)), float(np.arccos(np.clip(cos_tilt, -1.0, 1.0)))


def cup_contacts(
    truth: ToteRender,
    items: dict[int, Item],
    pose: GripperPose,
    *,
    camera: CameraConfig,
    gripper: GripperConfig,
    variation: np.ndarray,
) -> list[CupContact]:
    """Seal and force of every activated cup; ``variation`` scales each cup's force (vacuum spread)."""
    pixel_u, pixel_v, approach = pose.pixel_u, pose.pixel_v, pose.approach
    mpp = camera.metres_per_pixel
    h0 = float(sample_nearest(truth.height, np.array([pixel_u]), np.array([pixel_v]))[0])
    depth = camera.floor_distance_m - h0
    cups = np.asarray(gripper.cups, dtype=np.float64)[pose.active]
    cu, cv = cup_pixels(
        pixel_u,
        pixel_v,
        max(depth, 0.1),
        pose.wrist_rotation,
        cups[:, 0],
        cups[:, 1],
        fx=1.0 / mpp,
        fy=1.0 / mpp,
    )
    dx, dy = (cu - pixel_u) * mpp, (cv - pixel_v) * mpp
    ax, ay, az = approach
    h_tool = h0 + (ax * dx + ay * dy) / max(az, 0.2)
    radii = (gripper.cup_radius_m + np.array([-0.001, 0.0, 0.001])) / mpp
    ring_u = cu[:, None, None] + radii[None, :, None] * np.cos(_ANGLES)[None, None, :]
    ring_v = cv[:, None, None] + radii[None, :, None] * np.sin(_ANGLES)[None, None, :]
    ring_h = sample_nearest(truth.height, ring_u, ring_v).reshape(len(cu), -1).astype(np.float64)
    ring_id = sample_nearest(truth.top_uid, ring_u, ring_v).reshape(len(cu), -1)
    inner_r = 0.6 * gripper.cup_radius_m / mpp
    inner_u = np.concatenate([cu[:, None], cu[:, None] + inner_r * np.cos(_ANGLES[::6])[None, :]], axis=1)
    inner_v = np.concatenate([cv[:, None], cv[:, None] + inner_r * np.sin(_ANGLES[::6])[None, :]], axis=1)
    inner_h = sample_nearest(truth.height, inner_u, inner_v)
    offsets = ring_h.mean(axis=1) - h_tool
    # The tool descends until its first cup touches, then presses on by half a stroke.
    offsets -= float(offsets.max()) - 0.5 * gripper.stroke_m
    xs = (ring_u.reshape(len(cu), -1) - pixel_u) * mpp
    ys = (ring_v.reshape(len(cu), -1) - pixel_v) * mpp
    out = []
    for i in range(len(cu)):
        ids, counts = np.unique(ring_id[i], return_counts=True)
        uid = int(ids[np.argmax(counts)])
        share = float(counts.max() / counts.sum())
        seal = 0.0
        if uid <= 0:
            contact = "no_item"
        elif offsets[i] < -gripper.stroke_m:
            contact = "no_reach"
        else:
            item = items[uid]
            var, tilt = _plane_residual(xs[i], ys[i], ring_h[i], approach)
            fit = np.exp(-1e5 * (1.0 - 0.75 * item.compliance) * var)
            if (inner_h[i] > ring_h[i].mean() + 0.005).any():
                contact = "collision"
            elif tilt >= np.radians(30):
                contact = "tilt"
            else:
                contact = "sealed"
                material = (1.0 - item.porosity) ** 2 * (1.0 - WRAP_LEAK * item.wrap)
                seal = float(fit * np.exp(-25.0 * (1.0 - share)) * material)
        out.append(
            CupContact(
                uid=uid,
                seal=seal,
                force=gripper.cup_force_n * seal * float(variation[i]),
                position=(float(dx[i]), float(dy[i])),
                contact=contact,
            )
        )
    return out


def _torque_margin(
    item: Item, cups: list[CupContact], pick_xy: tuple[float, float], mpp: float, radius: float, accel: float
) -> float:
    forces = np.array([c.force for c in cups])
    total = forces.sum()
    if total <= 0:
        return -1.0
    pos = np.array([c.position for c in cups])
    centroid = (forces[:, None] * pos).sum(axis=0) / total
    com_u, com_v = item.com_pixel(mpp)
    com = np.array([(com_u - pick_xy[0]) * mpp, (com_v - pick_xy[1]) * mpp])
    arm = com - centroid
    dist = float(np.hypot(*arm))
    direction = arm / dist if dist > 1e-9 else np.array([1.0, 0.0])
    demand = item.mass_kg * (G + accel) * dist
    # A soft item bends instead of carrying the moment across the cup array: its outer cups peel.
    lever = radius + (1.0 - PEEL * item.compliance) * np.abs((pos - centroid) @ direction)
    capacity = float((forces * lever).sum())
    return 1.0 - demand / max(capacity, 1e-9)


def evaluate_pick(
    truth: ToteRender,
    items: dict[int, Item],
    target: int,
    pose: GripperPose,
    *,
    camera: CameraConfig,
    gripper: GripperConfig,
    rng: np.random.Generator | None,
    variation: np.ndarray | None = None,
) -> PickPhysics:
    """The physics and the outcome distribution of one pick of item ``target``.

    Each cup's force varies by ``LogNormal(0, 0.1)`` drawn from ``rng`` (none when ``rng`` is None), or
    by the given ``variation`` (to evaluate a counterfactual of the same attempt)."""
    pixel_u, pixel_v = pose.pixel_u, pose.pixel_v
    mpp = camera.metres_per_pixel
    if variation is None:
        n = len(pose.active)
        variation = rng.lognormal(0.0, 0.1, n) if rng is not None else np.ones(n)
    cups = cup_contacts(
        truth,
        items,
        pose,
        camera=camera,
        gripper=gripper,
        variation=variation,
    )
    by_item: dict[int, list[CupContact]] = {}
    for c in cups:
        if c.uid > 0 and c.force > 0.05 * gripper.cup_force_n:
            by_item.setdefault(c.uid, []).append(c)
    resting_on: dict[int, list[tuple[int, float]]] = {}
    for uid, below in truth.support.items():
        for under, share in below.items():
            resting_on.setdefault(under, []).append((uid, share))

    def load(uid: int) -> float:
        riders = sum(items[x].mass_kg * w for x, w in resting_on.get(uid, []) if x in items)
        return G * (items[uid].mass_kg + 0.5 * riders)

    lift = {
        uid: float(sigmoid((sum(c.force for c in cs) / load(uid) - 1.0) / 0.15))
        for uid, cs in by_item.items()
    }
    target_item = items[target]
    a_target = lift.get(target, 0.0)
    w_other = 1.0 - float(np.prod([1.0 - p for uid, p in lift.items() if uid != target]))
    riders = {x: 0.1 * w**2 for x, w in resting_on.get(target, []) if x in items}
    if target_item.class_name in ("envelope", "book"):  # thin items stick to porous sheets beneath them
        for under, w in truth.support.get(target, {}).items():
            if under in items and items[under].class_name == "envelope":
                riders[under] = max(riders.get(under, 0.0), 0.2 * (0.2 + target_item.porosity) * w)
    p_rider = 1.0 - float(np.prod([1.0 - p for p in riders.values()]))

    target_cups = by_item.get(target, [])
    f_target = float(sum(c.force for c in target_cups))
    accel = gripper.transport_accel_mps2
    required = target_item.mass_kg * (G + accel)
    force_margin = f_target / required - 1.0
    torque_dyn = _torque_margin(
        target_item, target_cups, (pixel_u, pixel_v), mpp, gripper.cup_radius_m, accel
    )
    torque_static = _torque_margin(
        target_item, target_cups, (pixel_u, pixel_v), mpp, gripper.cup_radius_m, 0.0
    )
    q = min(force_margin, torque_dyn)
    q_static = min(f_target / (target_item.mass_kg * G) - 1.0, torque_static)
    p_hold = sigmoid((q + 0.15) / 0.12)
    early = float(sigmoid((0.3 - q_static) / 0.12))

    a, w = a_target, w_other
    probs = {o: 0.0 for o in Outcome}
    probs[Outcome.NO_PICK] = (1 - a) * (1 - w)
    probs[Outcome.MISPICK] = (1 - a) * w
    probs[Outcome.MULTIPICK] = a * w + a * (1 - w) * p_rider
    alone = a * (1 - w) * (1 - p_rider)
    drop = alone * (1 - p_hold)
    broken_in_drop = drop * min(DROP_BREAK * target_item.fragility, 1.0)
    drop -= broken_in_drop
    probs[Outcome.DROP_IN_TOTE] = drop * (early + (1 - early) * 0.4)
    probs[Outcome.AMNESTY] = drop * (1 - early) * 0.6
    seal_on_target = float(np.mean([c.seal for c in target_cups])) if target_cups else 0.0
    crush = CRUSH * target_item.fragility**2 * seal_on_target
    held = alone * p_hold
    probs[Outcome.DAMAGE] = broken_in_drop + held * crush
    probs[Outcome.SUCCESS] = held * (1 - crush)
    total = sum(probs.values())
    probs = {o: p / total for o, p in probs.items()}
    return PickPhysics(
        target=target,
        cups=tuple(cups),
        lift_force=float(sum(c.force for c in cups)),
        required_force=float(required),
        force_margin=float(force_margin),
        torque_margin=float(torque_dyn),
        probabilities=probs,
        contact_lift={uid: p for uid, p in lift.items() if uid != target},
        riders=riders,
        p_rider=p_rider,
        variation=tuple(float(x) for x in variation),
    )


def benign(item: Item) -> Item:
    """``item`` as if its hidden properties did no harm: airtight, unwrapped, robust, its centre of mass at
    its footprint centre, and no heavier than its class and size suggest. Picks of it fail only by
    geometry (edges, clutter, neighbours); the difference to the item itself is what its hidden
    properties cost."""
    nominal = item.nominal_mass_kg if item.nominal_mass_kg > 0 else item.mass_kg
    return replace(
        item,
        porosity=0.0,
        wrap=0.0,
        fragility=0.0,
        com_offset_m=(0.0, 0.0),
        mass_kg=min(item.mass_kg, nominal),
    )


def sample_outcome(physics: PickPhysics, rng: np.random.Generator) -> tuple[Outcome, list[int]]:
    """Draw the outcome and the uids of the items that left the tote with the gripper."""
    codes = list(physics.probabilities)
    p = np.array([physics.probabilities[c] for c in codes])
    code = codes[int(rng.choice(len(codes), p=p / p.sum()))]
    target = physics.target
    if code in (Outcome.SUCCESS, Outcome.AMNESTY, Outcome.DAMAGE):
        return code, [target]
    if code == Outcome.MISPICK:
        others = physics.contact_lift
        if others:
            uids = list(others)
            weights = np.array([others[u] for u in uids]) + 1e-9
            return code, [uids[int(rng.choice(len(uids), p=weights / weights.sum()))]]
        return code, []
    if code == Outcome.MULTIPICK:
        extra = [
            u for u, pr in {**physics.contact_lift, **physics.riders}.items() if rng.random() < max(pr, 0.05)
        ]
        if not extra:
            pool = {**physics.contact_lift, **physics.riders}
            if pool:
                extra = [max(pool, key=lambda u: pool[u])]
        return code, [target, *extra]
    return code, []
