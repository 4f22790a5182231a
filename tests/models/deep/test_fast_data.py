"""The fast data path (``finetune.fast_data``, the default): the same inputs as the path before it
(RGB to the bit, depth to float32 rounding), every pick once per epoch, in an order fixed by the
seed, reading each scene-images row group once."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

pytest.importorskip("torch")

import numpy as np

from pickeval.features.crops import CropSet, CropWindow
from pickeval.lake import Lake
from pickeval.models.contract import labels_of
from pickeval.models.deep.data import PickStream, loader, usable_for
from pickeval.models.deep.inputs import crop_arrays, model_features
from tests.models.deep.conftest import tiny_config

if TYPE_CHECKING:
    from pathlib import Path


def test_fast_inputs_equal_the_torch_ones() -> None:
    rng = np.random.default_rng(3)
    depth = rng.integers(400, 1300, (48, 48)).astype(np.uint16)
    depth[rng.random((48, 48)) < 0.3] = 0
    crops = CropSet(
        window=CropWindow(0, 0, 48),
        rgb=rng.integers(0, 256, (48, 48, 3)).astype(np.uint8),
        depth=depth,
        semantic=rng.integers(0, 9, (48, 48)).astype(np.uint8),
        pick_location=np.zeros((48, 48), np.uint8),
    )
    modalities = ["rgb", "depth", "semseg", "pick_location"]
    for size in (48, 32):  # as cut, and resized
        plain = crop_arrays(crops, modalities, image_size=size)
        fast = crop_arrays(crops, modalities, image_size=size, fast=True)
        assert plain is not None and fast is not None
        np.testing.assert_array_equal(fast["rgb"], plain["rgb"])
        np.testing.assert_allclose(
            np.asarray(fast["depth"], np.float32), np.asarray(plain["depth"], np.float32), atol=1e-5
        )
        if size == 48:
            assert np.all(fast["depth"][0][depth == 0] == 0)  # invalid pixels stay 0
        for name in ("semseg", "pick_location"):
            np.testing.assert_array_equal(fast[name], plain[name])


def _stream(lake: Lake, *, fast: bool, epoch: int = 0) -> PickStream:
    config = tiny_config(**{"finetune.fast_data": fast})
    usable = usable_for(lake, config.finetune)
    ids = sorted(usable)[:120]
    features = model_features(lake, ids, config).values
    labels = labels_of(lake, ids)[0].astype(np.float32)
    return PickStream(
        lake.path, ids, usable, features, labels, config.finetune, train=True, seed=0, epoch=epoch
    )


def test_the_fast_augmented_epoch_sees_every_pick_once_in_a_seeded_order(crops_lake: Path) -> None:
    lake = Lake(crops_lake)
    plain = [int(i) for batch in _stream(lake, fast=False) for i in batch.index]
    fast = [int(i) for batch in _stream(lake, fast=True) for i in batch.index]
    assert sorted(fast) == sorted(plain) == sorted(set(plain))
    again = [int(i) for batch in _stream(lake, fast=True) for i in batch.index]
    assert again == fast
    other_epoch = [int(i) for batch in _stream(lake, fast=True, epoch=1) for i in batch.index]
    assert sorted(other_epoch) == sorted(fast) and other_epoch != fast


def test_row_group_chunks_read_each_group_once(crops_lake: Path) -> None:
    lake = Lake(crops_lake)
    stream = _stream(lake, fast=True)
    images = lake.scene_images()
    scenes = sorted({stream.scene_of[p] for p in stream.pick_ids})
    chunks = stream._row_group_chunks(scenes, images)
    assert sorted(s for c in chunks for s in c) == scenes
    locations = [{images.location(s) for s in chunk} for chunk in chunks]
    assert all(len(where) == 1 for where in locations)  # one read each
    assert len({next(iter(w)) for w in locations}) == len(chunks)  # never the same group twice


def test_a_worker_process_gives_the_batches_of_the_main_process(crops_lake: Path) -> None:
    """The training loader's worker starts from a fork server, not a fork of a process that has read
    the lake through delta-rs (whose runtime panics in such a child): a worker reads the same picks."""
    lake = Lake(crops_lake)
    lake.table("picks", columns=["pick_id"])  # the parent has used the Delta reader
    alone = sorted(int(i) for batch in _stream(lake, fast=True) for i in batch.index)
    worker = loader(_stream(lake, fast=True), workers=1)
    assert worker.multiprocessing_context is not None
    assert sorted(int(i) for batch in worker for i in batch.index) == alone
