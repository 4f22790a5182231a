"""``pickeval features`` killed with SIGKILL at a named step (`tests.support.kill_at`): what it left is
whole, and a rerun brings the lake to exactly the rows of a run that was never killed.

Workers write files; the driver commits each batch's features and crops in one lake transaction. A
kill anywhere before that transaction's manifest commit leaves no row of the batch in the snapshot
(files written, even a table committed, are invisible to it), so no kill leaves two rows of one pick.
On local disk and on S3 (`tests.support.lake_root`; on S3 a worker's file is uploaded, not renamed,
and the transaction claims the pending note first); the steps inside a commit are also reached in the
run's second transaction, after one batch committed whole."""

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
from tests.support.kill_at import IN_COMMIT, S3_ONLY, run_killed_at
from tests.support.s3 import upload_tree

from ._scenes import standard_scenes, write_lake

if TYPE_CHECKING:
    from pathlib import Path

    import pyarrow as pa

    from tests.support.lake_root import LakeRoot

BATCH = 2  # picks per task and per file: the 7 picks of the standard scenes make 4 files
SETTINGS = f"[features]\nbatch_picks = {BATCH}\ncrop_size = 32\npadding_px = 4\ncompute_crops = true\n"
BATCHES = (BATCH, 1)
"""The picks of the run's first two batches (each of whole scenes, at most ``BATCH`` picks)."""
STEPS = {
    "features-renaming": False,  # the first batch's features file written, not renamed into place
    "first-features-file": False,  # ... in place, its crops not written, nothing committed
    "note-claimed": False,  # S3: the first batch's transaction claimed the pending note
    "note-written": False,  # the note names the tables about to be committed, none is
    "table-committed": False,  # the first batch's crops table committed, its features and manifest not
    "manifest-committing": False,  # both tables committed, the manifest not
    "manifest-committed": True,  # the manifest committed, the note left
    "first-batch-committed": True,  # the first batch committed
}
"""Whether the lake's snapshot holds the cut batch when the run is killed at each step."""
CASES = [(step, 1) for step in STEPS if step not in ("note-written", "manifest-committed")] + [
    (step, 2) for step in IN_COMMIT
]
"""Every step in the run's first transaction, and the steps inside a commit in its second too
(note-written and manifest-committed in the second only), after one batch committed
whole."""


@pytest.fixture(scope="module")
def never_killed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The standard scenes' lake with the features of a run that was never killed."""
    root = tmp_path_factory.mktemp("never-killed")
    (root / "features.toml").write_text(SETTINGS)
    lake = write_lake(root / "lake", standard_scenes())
    compute_features(lake, load_feature_config(root / "features.toml"))
    return lake


def _rows(lake: Path, table: str) -> pa.Table:
    schema = FEATURES_SCHEMA if table == "features" else CROPS_SCHEMA
    return Lake(lake).table(table, schema=schema).sort_by("pick_id")


@pytest.mark.slow
@pytest.mark.parametrize(("step", "nth"), CASES)
def test_a_killed_feature_run_is_completed_by_a_rerun(
    never_killed: Path, lake_root: LakeRoot, step: str, nth: int
) -> None:
    if step in S3_ONLY and not lake_root.remote:
        pytest.skip(f"{step}: a step of a lake on S3 alone (`tests.support.kill_at.S3_ONLY`)")
    tmp_path, lake = lake_root.scratch, lake_root.lake
    (tmp_path / "features.toml").write_text(SETTINGS)
    config = load_feature_config(tmp_path / "features.toml")
    if lake_root.remote:
        upload_tree(write_lake(tmp_path / "to-upload", standard_scenes()), lake_root.arg)
    else:
        write_lake(lake, standard_scenes())
    args = [
        "features",
        "--lake",
        lake_root.arg,
        "--config",
        str(tmp_path / "features.toml"),
        "--workers",
        "1",
    ]
    run_killed_at(step, args, nth=nth)
    before, cut = sum(BATCHES[: nth - 1]), BATCHES[nth - 1]
    committed = before + cut * STEPS[step]
    assert _rows(lake, "features").num_rows == committed  # readable: whole files or none
    crops = set(_rows(lake, "crops")["pick_id"].to_pylist())  # committed with their batch's features
    assert crops <= set(_rows(lake, "features")["pick_id"].to_pylist())
    # An engine reading one Delta table sees its own latest commit: the cut batch's crops (committed
    # first) from "table-committed" on, its features at "manifest-committing", none of them twice.
    ahead = {"crops": ("table-committed", "manifest-committing"), "features": ("manifest-committing",)}
    for table, steps in ahead.items():
        assert lake_root.outside_rows(table) == committed + cut * (step in steps), table

    report = compute_features(lake, config)
    assert report.result.features == 7 - committed  # only what the killed run did not commit
    want, got = _rows(never_killed, "features"), _rows(lake, "features")
    assert got["pick_id"].to_pylist() == want["pick_id"].to_pylist()  # one row per pick, none twice
    assert got["nan_reason"].to_pylist() == want["nan_reason"].to_pylist()
    for name in FEATURE_NAMES:
        np.testing.assert_array_equal(got[name].to_numpy(), want[name].to_numpy(), err_msg=name)
    assert _rows(lake, "crops")["pick_id"].to_pylist() == _rows(never_killed, "crops")["pick_id"].to_pylist()
    assert lake_root.outside_rows("features") == lake_root.outside_rows("crops") == 7  # rolled back
