"""Features, crops and a split on a lake on S3 (moto's server on loopback): the rows of the same run on
disk, through the same write path (write-once files uploaded by the workers, committed by the driver);
a run killed at each step of its commit, on S3 as on disk: tests/features/test_kill.py."""

from __future__ import annotations

from typing import TYPE_CHECKING

import polars as pl
import pytest

from pickeval.features import CROPS_SCHEMA, FEATURES_SCHEMA, compute_features, load_feature_config
from pickeval.lake import Lake, storage
from pickeval.splits import make_split
from tests.support.s3 import MOTO_MISSING, S3Env, moto_available, upload_tree

from ._scenes import standard_scenes, write_lake

if TYPE_CHECKING:
    from pathlib import Path

    import pyarrow as pa

    from pickeval.features.config import FeatureConfig

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not moto_available(), reason=MOTO_MISSING)]

BATCH = 2
SETTINGS = f"[features]\nbatch_picks = {BATCH}\ncrop_size = 32\npadding_px = 4\ncompute_crops = true\n"


def _rows(lake: Path | str, table: str) -> pa.Table:
    schema = FEATURES_SCHEMA if table == "features" else CROPS_SCHEMA
    return Lake(lake).table(table, schema=schema).sort_by("pick_id")


def _same_rows(a: Path | str, b: Path | str) -> None:
    for table in ("features", "crops"):  # polars compares NaN equal (a feature may be NaN)
        assert pl.DataFrame(_rows(a, table)).equals(pl.DataFrame(_rows(b, table))), table


def _config(tmp_path: Path) -> FeatureConfig:
    (tmp_path / "features.toml").write_text(SETTINGS)
    return load_feature_config(tmp_path / "features.toml")


def _lakes(tmp_path: Path, s3_env: S3Env) -> tuple[Path, str]:
    """The standard scenes' lake on disk, and a copy of it on S3."""
    local = write_lake(tmp_path / "local", standard_scenes())
    upload_tree(write_lake(tmp_path / "to-upload", standard_scenes()), s3_env.uri("lake"))
    return local, s3_env.uri("lake")


def test_features_and_a_split_on_s3_are_those_on_disk(tmp_path: Path, s3_env: S3Env) -> None:
    config = _config(tmp_path)
    local, remote = _lakes(tmp_path, s3_env)
    compute_features(local, config)
    compute_features(remote, config)
    _same_rows(remote, local)
    assert all(storage.is_remote(p) for p in Lake(remote).files("features"))
    make_split(local, name="default")
    make_split(remote, name="default")
    key = ["pick_id", "role"]
    assert (
        Lake(remote)
        .table("splits", columns=key)
        .sort_by("pick_id")
        .equals(Lake(local).table("splits", columns=key).sort_by("pick_id"))
    )
    again = compute_features(remote, config)  # up to date: nothing written again
    assert (again.result.features, len(again.result.files)) == (0, 0)
