"""The target's hidden properties travel from the cell's ``SimTruth`` into the lake's ``sim_truth``."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.ingest import IngestOptions, ingest
from pickeval.ingest.picks import TARGET_PROPERTY_FIELDS, truth_values
from pickeval.lake import Lake
from pickeval.schemas.lake import SIM_TRUTH
from pickeval.sim.cell import PickCell
from pickeval.sim.config import CellConfig
from pickeval.sim.logwriter import write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

_FORMAT_1_TRUTH = {
    "target_item": 4,
    "cup_seal": [0.9],
    "cup_item": [4],
    "lift_force": 10.0,
    "required_force": 5.0,
    "force_margin": 1.0,
    "torque_margin": 0.5,
    "lifted_items": [4],
    "p_success": 0.9,
    "code_name": "success",
}


def test_every_property_field_is_a_lake_column() -> None:
    assert set(TARGET_PROPERTY_FIELDS) <= set(SIM_TRUTH.names)


def test_a_truth_written_before_format_2_reads_with_null_properties() -> None:
    values = truth_values(_FORMAT_1_TRUTH)
    assert values["p_success"] == 0.9
    assert all(values[col] is None for col in TARGET_PROPERTY_FIELDS)


def test_hidden_properties_of_the_target_reach_the_lake(tmp_path: Path) -> None:
    cfg = replace(CellConfig(cell_id="cell-h"), seed=2)
    scenes = list(PickCell(cfg, render_colour=False).run(6))
    write_cell_log(iter(scenes), tmp_path / "logs", config=cfg)
    ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(workers=1))
    rows = {r["attempt_id"]: r for r in Lake(tmp_path / "lake").table("sim_truth").to_pylist()}
    picked = [s for s in scenes if s.target is not None]
    assert picked and len(rows) == len(picked)
    for scene in picked:
        row, item = rows[scene.attempt_id], scene.target
        assert item is not None and row["target_item"] == item.uid
        assert row["target_class"] == item.semantic_class
        assert row["mass_kg"] == pytest.approx(item.mass_kg, rel=1e-5)
        assert row["porosity"] == pytest.approx(item.porosity, abs=1e-6)
        assert row["wrap"] == pytest.approx(item.wrap, abs=1e-6)
        assert (row["com_x_m"], row["com_y_m"]) == pytest.approx(item.com_offset_m, abs=1e-6)
        assert row["fragility"] == pytest.approx(item.fragility, abs=1e-6)
        assert row["compliance"] == pytest.approx(item.compliance, abs=1e-6)
        container = item.class_name in ("bottle", "transparent")
        assert math.isnan(row["fill"]) != container
        assert row["p_success_benign"] == pytest.approx(scene.p_success_benign, abs=1e-6)
        assert scene.physics is not None
        assert row["p_rider"] == pytest.approx(scene.physics.p_rider, abs=1e-6)


def test_the_centre_of_mass_distance_is_taken_at_the_pick() -> None:
    # A failed pick nudges its target: the distance must be the one the gripper met, before the nudge.
    cfg = replace(CellConfig(cell_id="cell-n"), seed=4)
    cell = PickCell(cfg, render_colour=False)
    mpp = cfg.camera.metres_per_pixel
    for _ in range(12):
        pose_before = {it.uid: (it.u, it.v, it.theta) for it in cell.tote.items}
        scene = cell.step(0)
        if scene.target is None or scene.executed is None:
            continue
        u, v, theta = pose_before[scene.target.uid]
        moved = replace(scene.target, u=u, v=v, theta=theta, _cache={})
        com_u, com_v = moved.com_pixel(mpp)
        expected = np.hypot(com_u - scene.executed.pixel_u, com_v - scene.executed.pixel_v) * mpp
        assert scene.com_pick_distance_m == pytest.approx(expected, abs=1e-9)
