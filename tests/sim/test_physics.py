"""Suction physics on hand-built scenes with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from pickeval.schemas.outcomes import Outcome
from pickeval.sim.physics import benign

from ._scenes import CONFIG, MPP, item, pick, tote

CX, CY = CONFIG.camera.cx, CONFIG.camera.cy


def test_flat_box_under_all_cups_seals_and_lifts() -> None:
    truth, items = tote(item(1, u=CX, v=CY))
    physics = pick(truth, items, 1, u=CX, v=CY)
    assert len(physics.cups) == len(CONFIG.gripper.cups)
    assert all(c.uid == 1 and c.contact == "sealed" for c in physics.cups)
    assert min(c.seal for c in physics.cups) > 0.95
    assert physics.force_margin > 1.0
    assert physics.p_success > 0.95


def test_cup_over_an_edge_leaks() -> None:
    # The box's right edge runs through the outer cups' column when the box is shifted left.
    half_length_px = 0.1 / MPP
    cup_x_px = 0.045 / MPP
    truth, items = tote(item(1, u=CX - half_length_px + cup_x_px, v=CY))
    physics = pick(truth, items, 1, u=CX, v=CY)
    by_x: dict[float, list[float]] = {round(x, 3): [] for x, _ in CONFIG.gripper.cups}
    for (x, _), cup in zip(CONFIG.gripper.cups, physics.cups, strict=True):
        by_x[round(x, 3)].append(cup.seal)
    assert max(by_x[0.045]) < 0.2  # ring straddles the edge: leaks
    assert min(by_x[-0.015]) > 0.9  # well inside: seals


def test_cup_across_two_items_leaks() -> None:
    # Two touching boxes of equal height; their seam runs along u = CX.
    truth, items = tote(item(1, u=CX - 0.1 / MPP, v=CY), item(2, u=CX + 0.1 / MPP, v=CY))
    # Cup 1 sits at x = -15 mm: with the pick 15 mm right of the seam, its centre is on the seam.
    physics = pick(truth, items, 2, u=CX + 0.015 / MPP, v=CY, cups=np.array([1, 3]))
    on_seam, on_right = physics.cups
    assert on_seam.seal < 0.2
    assert on_right.uid == 2 and on_right.seal > 0.9


def test_porous_item_leaks() -> None:
    tight = tote(item(1, u=CX, v=CY, porosity=0.0))
    porous = tote(item(1, u=CX, v=CY, porosity=0.8, cls="plush"))
    seal_tight = np.mean([c.seal for c in pick(*tight, 1, u=CX, v=CY).cups])
    p = pick(*porous, 1, u=CX, v=CY)
    seal_porous = np.mean([c.seal for c in p.cups])
    assert seal_porous < 0.1 * seal_tight
    assert p.lift_force < 0.1 * CONFIG.gripper.cup_force_n * len(CONFIG.gripper.cups)


def test_heavy_item_on_two_cups_far_from_its_centre_of_mass_drops() -> None:
    # 3 kg, centre of mass 8 cm to the right; only the two left-most cups are active.
    heavy = item(1, u=CX, v=CY, length=0.26, width=0.16, mass=3.0, com=(0.08, 0.0))
    truth, items = tote(heavy)
    left_cups = np.array([0, 4])
    weak = pick(truth, items, 1, u=CX, v=CY, cups=left_cups)
    strong = pick(truth, items, 1, u=CX + 0.08 / MPP, v=CY)  # all cups, centred on the centre of mass
    assert weak.torque_margin < 0
    assert weak.probabilities[Outcome.DROP_IN_TOTE] + weak.probabilities[Outcome.AMNESTY] > 0.5
    assert strong.p_success > 0.9


def test_item_lying_on_the_target_makes_a_multipick_more_likely() -> None:
    target = item(1, u=CX, v=CY, length=0.26, width=0.18, height=0.05)
    # A thin envelope resting wholly on the target's far end, clear of the gripper.
    on_top = item(
        2,
        u=CX + 0.085 / MPP,
        v=CY,
        length=0.08,
        width=0.1,
        height=0.01,
        mass=0.1,
        cls="envelope",
        compliance=0.6,
    )
    alone = pick(*tote(target), 1, u=CX - 0.03 / MPP, v=CY)
    truth, items = tote(target, on_top)
    assert 1 in truth.support[2]
    loaded = pick(truth, items, 1, u=CX - 0.03 / MPP, v=CY, cups=np.array([0, 1, 4, 5]))
    assert loaded.probabilities[Outcome.MULTIPICK] > alone.probabilities[Outcome.MULTIPICK] + 0.05
    assert 2 in loaded.riders


def test_probabilities_form_a_distribution() -> None:
    truth, items = tote(item(1, u=CX, v=CY), item(2, u=CX + 0.05 / MPP, v=CY + 0.05 / MPP, height=0.02))
    physics = pick(truth, items, 1, u=CX - 0.05 / MPP, v=CY - 0.03 / MPP)
    total = sum(physics.probabilities.values())
    assert total == pytest.approx(1.0)
    assert all(0.0 <= p <= 1.0 for p in physics.probabilities.values())


def test_loose_wrap_leaks_under_the_cups() -> None:
    tight = pick(*tote(item(1, u=CX, v=CY)), 1, u=CX, v=CY)
    wrapped = pick(*tote(item(1, u=CX, v=CY, wrap=1.0)), 1, u=CX, v=CY)
    assert np.mean([c.seal for c in wrapped.cups]) < 0.35 * np.mean([c.seal for c in tight.cups])


def test_fragile_items_are_damaged_more_often() -> None:
    robust = pick(*tote(item(1, u=CX, v=CY)), 1, u=CX, v=CY)
    fragile = pick(*tote(item(1, u=CX, v=CY, fragility=0.9)), 1, u=CX, v=CY)
    assert fragile.probabilities[Outcome.DAMAGE] > robust.probabilities[Outcome.DAMAGE] + 0.1


def test_a_soft_item_peels_off_under_an_off_centre_load() -> None:
    def torque(compliance: float) -> float:
        heavy = item(1, u=CX, v=CY, length=0.26, width=0.16, mass=1.5, com=(0.06, 0.0), compliance=compliance)
        return pick(*tote(heavy), 1, u=CX, v=CY).torque_margin

    assert torque(0.9) < torque(0.1) - 0.1


def test_the_benign_target_removes_what_hidden_properties_cost() -> None:
    harmful = item(1, u=CX, v=CY, porosity=0.5, wrap=0.6, fragility=0.8, com=(0.06, 0.03), mass=1.2)
    actual = pick(*tote(harmful), 1, u=CX, v=CY)
    harmless = pick(*tote(benign(harmful)), 1, u=CX, v=CY)
    assert harmless.p_success > actual.p_success + 0.2
