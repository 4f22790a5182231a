"""`scene_features` reads the windows of every candidate of a scene at once; it gives each candidate
what the pick-by-pick computation (`tests/features/_reference.py`) gives it, and a pick alone gets,
bit for bit, what it gets among its scene's candidates."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.features.candidates import _observations, plan_candidates
from pickeval.features.expert import pick_features, scene_features
from pickeval.features.registry import FEATURE_NAMES
from pickeval.features.scene import SceneContext
from pickeval.lake import Lake
from tests.features._reference import reference_features
from tests.support.candidate_lake import CANDIDATE_CONFIG, build_candidate_lake
from tests.support.model_lake import shared

if TYPE_CHECKING:
    from pickeval.features.scene import Pick, SceneObservation

CONFIG = replace(CANDIDATE_CONFIG, batch_picks=1_000_000)
# Values from least squares: their sums run in another order, so they agree to rounding. The quadric
# is solved on columns scaled to unit norm; the reference's `lstsq` on the raw columns (metres squared
# beside ones) is itself only this close to the exact fit (~1e-8 to 2e-7 on the bundled cells).
FITTED = {
    "surface_normal_angle_deg": (1e-9, 1e-9),
    "approach_normal_angle_deg": (1e-9, 1e-9),
    "surface_roughness_mm": (1e-9, 1e-12),
    "depth_gradient_mm_per_px": (1e-12, 1e-12),
    "cup_planarity_mean_mm": (1e-9, 1e-12),
    "cup_planarity_max_mm": (1e-9, 1e-12),
    "cup_tilt_mean_deg": (1e-9, 1e-9),
    "cup_tilt_max_deg": (1e-9, 1e-9),
    "surface_curvature_per_m": (1e-6, 1e-9),
}


def _variants(picks: list[Pick], width: int, height: int) -> list[Pick]:
    """The scene's candidates and, from its first, the cases its own rarely hold: windows cut by each
    image border and corner, a pick outside the image, no logged depth, no approach, no active cup."""
    first = picks[0]
    out = list(picks)
    for u, v in (
        (0.2, 100.0),
        (2.6, 3.4),
        (width - 1.0, 50.0),
        (300.0, height - 0.6),
        (width - 2.0, height - 2.0),
    ):
        out.append(replace(first, pick_id=f"{first.pick_id}@{u},{v}", pixel_u=u, pixel_v=v))
    out.append(replace(first, pick_id=f"{first.pick_id}@outside", pixel_u=-3.0))
    out.append(replace(first, pick_id=f"{first.pick_id}@no-z", z=float("nan")))
    out.append(replace(first, pick_id=f"{first.pick_id}@no-approach", approach=(0.0, 0.0, 0.0)))
    out.append(replace(first, pick_id=f"{first.pick_id}@no-cups", cup_mask=0))
    return out


@pytest.fixture(scope="module")
def scenes(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[SceneObservation, list[Pick]]]:
    lake = shared("candidates", lambda: build_candidate_lake(tmp_path_factory.mktemp("candidates")))
    _, tasks = plan_candidates(Lake(lake), CONFIG)
    out = []
    for task in tasks:
        for scene_id, obs in _observations(task):
            assert obs is not None and obs.intrinsics is not None
            picks = [pick for _, pick in task.candidates[scene_id]]
            out.append((obs, _variants(picks, obs.intrinsics.width, obs.intrinsics.height)))
    assert len(out) >= 10
    return out


def test_every_candidate_gets_the_pick_by_pick_values(
    scenes: list[tuple[SceneObservation, list[Pick]]],
) -> None:
    compared = 0
    for obs, picks in scenes:
        rows = scene_features(picks, obs, SceneContext.from_observation(obs, CONFIG), CONFIG)
        reference_ctx = SceneContext.from_observation(obs, CONFIG)
        for pick, row in zip(picks, rows, strict=True):
            expected = reference_features(pick, obs, reference_ctx, CONFIG)
            assert row.nan_reason == expected.nan_reason, pick.pick_id
            for name in FEATURE_NAMES:
                got, want = row.values[name], expected.values[name]
                if name in FITTED and not (math.isnan(got) and math.isnan(want)):
                    rtol, atol = FITTED[name]
                    assert got == pytest.approx(want, rel=rtol, abs=atol), (pick.pick_id, name)
                else:  # counts, shares of pixel counts, heights, order statistics: the same numbers
                    assert got == want or (math.isnan(got) and math.isnan(want)), (pick.pick_id, name)
            compared += 1
    assert compared > 200
    reasons = {r for obs, picks in scenes for r in _reasons(picks, obs)}
    # The variants reach the refusals the batch must keep in the order the single pick reaches them.
    assert {"pick_outside_image", "no_active_cups"} <= reasons


def _reasons(picks: list[Pick], obs: SceneObservation) -> set[str]:
    rows = scene_features(picks, obs, SceneContext.from_observation(obs, CONFIG), CONFIG)
    return {reason for row in rows for reason in (row.nan_reason or "").split(";") if reason}


def test_a_pick_alone_gets_what_it_gets_among_the_candidates(
    scenes: list[tuple[SceneObservation, list[Pick]]],
) -> None:
    for obs, picks in scenes:
        together = scene_features(picks, obs, SceneContext.from_observation(obs, CONFIG), CONFIG)
        alone_ctx = SceneContext.from_observation(obs, CONFIG)
        for k, pick in enumerate(picks):
            alone = pick_features(pick, obs, alone_ctx, CONFIG)
            assert alone.nan_reason == together[k].nan_reason
            got = np.array([together[k].values[n] for n in FEATURE_NAMES])
            want = np.array([alone.values[n] for n in FEATURE_NAMES])
            assert np.array_equal(got, want, equal_nan=True), pick.pick_id
        subset = list(range(len(picks)))[::-2]  # any subset too: every other candidate, in reverse
        some = scene_features(
            [picks[k] for k in subset], obs, SceneContext.from_observation(obs, CONFIG), CONFIG
        )
        for k, row in zip(subset, some, strict=True):
            got = np.array([row.values[n] for n in FEATURE_NAMES])
            want = np.array([together[k].values[n] for n in FEATURE_NAMES])
            assert np.array_equal(got, want, equal_nan=True), picks[k].pick_id
