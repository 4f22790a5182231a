"""Pretraining data: aligned crops of every modality, streamed by row group, split among workers."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

pytest.importorskip("torch")

import torch
from torch.utils.data import DataLoader

from pickeval.errors import LakeError
from pickeval.models.deep import EncoderConfig, MultiMAEPretrain, PretrainConfig
from pickeval.models.deep.normalise import RGB_MEAN, RGB_STD
from pickeval.models.deep.scenes import (
    CropWindow,
    SceneCropConfig,
    ScenePretrainData,
    crop_scene,
    crop_window,
)
from tests.features._scenes import adjacent_boxes, flat_box, stacked_boxes, standard_scenes, write_lake

if TYPE_CHECKING:
    from pathlib import Path

SMALL = SceneCropConfig(image_size=32)


@pytest.fixture(scope="module")
def scene_lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six hand-built scenes in three row groups of two; one scene has no depth."""
    return write_lake(tmp_path_factory.mktemp("scenes") / "lake", standard_scenes())


def checkerboard(
    height: int = 96, width: int = 128, cell: int = 16
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    yy, xx = np.mgrid[:height, :width]
    board = ((yy // cell + xx // cell) % 2).astype(np.int64)
    rgb = np.stack([board * 50, board * 200, np.zeros_like(board)], axis=2).astype(np.uint8)
    depth = (1000 - 100 * board).astype(np.uint16)
    classes = (board * 3 + 1).astype(np.uint8)  # labels 1 and 4
    return rgb, depth, classes


def test_an_unscaled_window_cuts_every_modality_at_the_same_place() -> None:
    rgb, depth, classes = checkerboard()
    yy, xx = np.mgrid[:96, :128]
    depth = (1 + yy * 128 + xx).astype(np.uint16)  # every pixel its own value
    sample = crop_scene(rgb, depth, classes, CropWindow(10, 20, 32, 32, flip=False), SMALL)
    valid = sample["depth_valid"][0].bool()
    assert valid.all()
    # Standardisation is monotone: the ordering of the cut depth values is the source's.
    cut = torch.from_numpy(depth[10:42, 20:52].astype(np.float32))
    assert torch.equal(sample["depth"][0].flatten().argsort(), cut.flatten().argsort())
    # The class map samples the centre of each 4 x 4 block (pixel-centre nearest neighbour).
    assert torch.equal(sample["semseg"], torch.from_numpy(classes[12:42:4, 22:52:4].astype(np.int64)))
    green = sample["rgb"][1] * RGB_STD[1] + RGB_MEAN[1]
    torch.testing.assert_close(green, torch.from_numpy(rgb[10:42, 20:52, 1] / 255.0).float())


def test_flips_and_resizes_keep_the_modalities_aligned() -> None:
    rgb, depth, classes = checkerboard(cell=24)
    plain = crop_scene(rgb, depth, classes, CropWindow(5, 7, 80, 100, flip=False), SMALL)
    flipped = crop_scene(rgb, depth, classes, CropWindow(5, 7, 80, 100, flip=True), SMALL)
    for key in plain:
        assert torch.equal(flipped[key], plain[key].flip(-1)), key
    board_from_depth = plain["depth"][0] < 0  # the near squares (900 mm)
    board_from_rgb = plain["rgb"][1] > 0
    assert float((board_from_depth == board_from_rgb).float().mean()) > 0.95
    # Each label of the 1/4 map against the depth at its block's centre: apart only on cell edges.
    board_from_classes = plain["semseg"] == 4
    assert float((board_from_depth[2::4, 2::4] == board_from_classes).float().mean()) > 0.85


def test_windows_keep_to_the_image_and_the_configured_shapes() -> None:
    rng = np.random.default_rng(0)
    config = SceneCropConfig(image_size=32)
    flips = 0
    for _ in range(500):
        w = crop_window(rng, 512, 612, config)
        assert w.top >= 0 and w.top + w.height <= 512 and w.left >= 0 and w.left + w.width <= 612
        assert 0.2 * 0.97 <= w.height * w.width / (512 * 612) <= 1.0
        assert 3 / 4 * 0.95 <= w.width / w.height <= 4 / 3 * 1.05
        flips += w.flip
    assert 200 < flips < 300
    thin = crop_window(rng, 10, 400, SceneCropConfig(min_scale=0.9))  # no try fits: centred fallback
    assert thin.height == 10 and thin.width == round(10 * 4 / 3)


def test_the_lake_streams_aligned_samples(scene_lake: Path) -> None:
    data = ScenePretrainData(scene_lake, config=SMALL, seed=1)
    assert data.scene_count == 6 and len(data.row_groups) == 3
    samples = list(data)
    assert len(samples) == 5  # the scene without depth is skipped
    agreement = []
    for s in samples:
        assert s["rgb"].shape == (3, 32, 32) and s["rgb"].dtype == torch.float32
        assert s["depth"].shape == (1, 32, 32) and s["depth_valid"].shape == (1, 32, 32)
        assert s["semseg"].shape == (8, 8) and s["semseg"].dtype == torch.int64
        assert int(s["semseg"].min()) >= 0 and int(s["semseg"].max()) <= 9
        box_rgb = s["rgb"][1] > (145 / 255 - RGB_MEAN[1]) / RGB_STD[1]  # boxes are green 200, floor 90
        box_classes = (s["semseg"] > 0).repeat_interleave(4, 0).repeat_interleave(4, 1)
        agreement.append(float((box_rgb == box_classes).float().mean()))
    assert min(agreement) > 0.9
    assert any(int(s["semseg"].max()) == 6 for s in samples) or any(
        int(s["semseg"].max()) == 4 for s in samples
    )


def test_seeds_fix_the_stream_and_epochs_draw_new_windows(scene_lake: Path) -> None:
    def stream(seed: int, epochs: int = 1) -> list[torch.Tensor]:
        return [s["depth"] for s in ScenePretrainData(scene_lake, config=SMALL, seed=seed, epochs=epochs)]

    first = stream(3)
    assert all(torch.equal(a, b) for a, b in zip(first, stream(3), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(first, stream(4), strict=True))
    two = stream(3, epochs=2)
    assert len(two) == 10
    assert not all(torch.equal(a, b) for a, b in zip(two[:5], two[5:], strict=True))


def test_workers_share_out_the_row_groups(scene_lake: Path) -> None:
    data = ScenePretrainData(scene_lake, config=SMALL, seed=0)
    loader = DataLoader(data, batch_size=2, num_workers=2)
    batches = list(loader)
    assert sum(len(b["rgb"]) for b in batches) == 5  # each scene once: disjoint row groups
    assert batches[0]["semseg"].shape[1:] == (8, 8)
    seen = torch.cat([b["depth"].flatten(1) for b in batches])
    single = torch.stack([s["depth"].flatten() for s in data])
    assert len(torch.unique(seen, dim=0)) == 5 and len(single) == 5


def test_scene_filters_and_empty_lakes(scene_lake: Path, tmp_path: Path) -> None:
    data = ScenePretrainData(scene_lake, config=SMALL)
    first = data.row_groups[0].scene_ids
    assert len(list(ScenePretrainData(scene_lake, config=SMALL, scene_ids=first))) <= 2
    with pytest.raises(LakeError, match="no scene images of the given scenes"):
        ScenePretrainData(scene_lake, config=SMALL, scene_ids=["nope"])


def test_a_pretraining_step_runs_on_the_stream(scene_lake: Path) -> None:
    model = MultiMAEPretrain(
        EncoderConfig(dim=16, depth=1, heads=2, image_size=32),
        PretrainConfig(decoder_dim=16, decoder_depth=1, decoder_heads=2),
    )
    batch = next(iter(DataLoader(ScenePretrainData(scene_lake, config=SMALL), batch_size=4)))
    loss, parts = model(batch, generator=torch.Generator().manual_seed(0))
    loss.backward()
    assert set(parts) == {"rgb", "depth", "semseg"}
    assert torch.isfinite(loss)


def test_every_partition_paints_its_own_segments(tmp_path: Path) -> None:
    """Two days: the classes of each day's segments reach its scenes' maps (label = class + 1)."""
    lake = write_lake(tmp_path / "lake", [flat_box(0), stacked_boxes(3)], tag="a")
    write_lake(lake, [adjacent_boxes(11)], tag="b", date="2026-03-03")
    whole = SceneCropConfig(image_size=64, min_scale=1.0, flip=0.0)  # the whole image, unflipped
    data = ScenePretrainData(lake, config=whole)
    assert data.scene_count == 3 and len({g.partition for g in data.row_groups}) == 2
    labels = [set(torch.unique(s["semseg"]).tolist()) for s in data]
    assert sorted(map(sorted, labels)) == [[0, 1], [0, 1, 4], [0, 1, 6]]


def test_the_workers_read_no_delta_log(scene_lake: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A forked DataLoader worker must not open the lake: delta-rs's runtime panics in a forked child of
    a process that used it. The dataset names its segments files in the parent; iterating it reads
    them with plain Parquet reads, so a snapshot read during iteration is a failure here."""
    data = ScenePretrainData(scene_lake, config=SMALL, seed=0)

    def no_snapshot(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("the lake's snapshot was read while iterating")

    monkeypatch.setattr("pickeval.lake.store.Lake.files", no_snapshot)
    monkeypatch.setattr("pickeval.lake.store.Lake.table", no_snapshot)
    assert sum(1 for _ in data) == 5
