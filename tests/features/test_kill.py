"""``pickeval features`` killed with SIGKILL at a named step (`tests.support.kill_at`): what it left is
whole, and a rerun brings the lake to exactly the rows of a run that was never killed.

Workers write files; the driver commits each batch's features and crops in one lake transaction. A
kill anywhere before that transaction's manifest commit leaves no row of the batch in the snapshot
(files written, even a table committed, are invisible to it), so no kill leaves two rows of one pick."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.features import (
    CROPS_SCHEMA,
    FEATURE_NAMES,
    FEATURES_SCHEMA,
    compute_features,
    load_feature_config,
)
from pickeval.lake import Lake
from tests.support.kill_at import run_killed_at

from ._scenes import standard_scenes, write_lake

if TYPE_CHECKING:
    from pathlib import Path

    import pyarrow as pa

BATCH = 2  # picks per task and per file: the 7 picks of the standard scenes make 4 files
SETTINGS = f"[features]\nbatch_picks = {BATCH}\ncrop_size = 32\npadding_px = 4\ncompute_crops = true\n"
ROWS_AT = {
    "features-renaming": 0,  # the first batch's features file written, not renamed into place
    "first-features-file": 0,  # ... in place, its crops not written, nothing committed
    "table-committed": 0,  # the first batch's features table committed, its crops and manifest not
    "manifest-committing": 0,  # both tables committed, the manifest not
    "first-batch-committed": BATCH,  # the first batch committed
}
"""Committed feature rows when the run is killed at each step."""


def _rows(lake: Path, table: str) -> pa.Table:
    schema = FEATURES_SCHEMA if table == "features" else CROPS_SCHEMA
    return Lake(lake).table(table, schema=schema).sort_by("pick_id")


@pytest.mark.slow
@pytest.mark.parametrize("step", list(ROWS_AT))
def test_a_killed_feature_run_is_completed_by_a_rerun(tmp_path: Path, step: str) -> None:
    (tmp_path / "features.toml").write_text(SETTINGS)
    config = load_feature_config(tmp_path / "features.toml")
    never_killed = write_lake(tmp_path / "never-killed", standard_scenes())
    compute_features(never_killed, config)
    lake = write_lake(tmp_path / "lake", standard_scenes())
    args = ["features", "--lake", str(lake), "--config", str(tmp_path / "features.toml"), "--workers", "1"]
    run_killed_at(step, args)
    assert _rows(lake, "features").num_rows == ROWS_AT[step]  # readable: whole files or none
    crops = set(_rows(lake, "crops")["pick_id"].to_pylist())  # committed with their batch's features
    assert crops <= set(_rows(lake, "features")["pick_id"].to_pylist())

    report = compute_features(lake, config)
    assert report.result.features == 7 - ROWS_AT[step]  # only what the killed run did not commit
    want, got = _rows(never_killed, "features"), _rows(lake, "features")
    assert got["pick_id"].to_pylist() == want["pick_id"].to_pylist()  # one row per pick, none twice
    assert got["nan_reason"].to_pylist() == want["nan_reason"].to_pylist()
    for name in FEATURE_NAMES:
        np.testing.assert_array_equal(got[name].to_numpy(), want[name].to_numpy(), err_msg=name)
    assert _rows(lake, "crops")["pick_id"].to_pylist() == _rows(never_killed, "crops")["pick_id"].to_pylist()
