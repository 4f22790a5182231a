"""The registry's notes on the bundled item cell, checked on a simulated lake: the features they call
constant are, and every other feature varies (``occlusion_share`` among them, constant 0 before v2)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.features.registry import FEATURE_NAMES, FEATURES, FEATURES_SCHEMA
from pickeval.lake import Lake

if TYPE_CHECKING:
    from pathlib import Path

CONSTANT = {
    "gripper_cups": 8.0,
    "cups_on_neighbour": 0.0,
    "cup_neighbour_share": 0.0,
    "floor_depth_m": 1.2,
}
NEAR = {"cup_target_share": (0.99, 1.0), "cup_background_share": (0.0, 0.01)}
SAME_AS = {"cups_on_target": "active_cups"}


@pytest.mark.slow
def test_the_notes_name_the_features_constant_on_the_item_cell(sim_lake: Path) -> None:
    table = Lake(sim_lake).table("features", schema=FEATURES_SCHEMA)
    values = {n: table[n].to_numpy(zero_copy_only=False).astype(np.float64) for n in FEATURE_NAMES}
    noted = {f.name for f in FEATURES if f.note}
    assert noted == {*CONSTANT, *NEAR, *SAME_AS}
    for name, constant in CONSTANT.items():
        np.testing.assert_allclose(values[name], constant, rtol=0, atol=1e-6, err_msg=name)
    for name, (low, high) in NEAR.items():
        assert low <= values[name].min() and values[name].max() <= high, name
    for name, other in SAME_AS.items():
        np.testing.assert_array_equal(values[name], values[other], err_msg=name)
    for name in set(FEATURE_NAMES) - noted:
        finite = values[name][np.isfinite(values[name])]
        assert np.unique(finite).size > 1, f"{name} is constant on the item cell: give it a note"
    assert np.mean(values["occlusion_share"] > 0) > 0.3
