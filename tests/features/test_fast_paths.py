"""The sort-based statistics, the median height by counting depths and the Arrow blob helpers give
exactly what the plain numpy and pyarrow calls they replace give."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from pickeval.features.crop_table import binary_column
from pickeval.features.depth import height_m
from pickeval.features.item import _median_height
from pickeval.features.stats import distinct, median, nearest_rank
from pickeval.lake.images import blob_buffers


@pytest.mark.parametrize("size", [1, 2, 9, 10, 4097])
def test_median_equals_numpy(size: int) -> None:
    rng = np.random.default_rng(size)
    for dtype in (np.float32, np.float64, np.uint16):
        values: np.ndarray = (
            rng.normal(100.0, 20.0, size) if dtype != np.uint16 else rng.integers(0, 900, size)
        ).astype(dtype)
        assert median(values) == float(np.median(values))


def test_median_of_nothing_is_nan() -> None:
    assert np.isnan(median(np.array([], np.float32)))


@pytest.mark.parametrize("percentile", [0.0, 50.0, 98.0, 100.0])
def test_nearest_rank_equals_partition(percentile: float) -> None:
    values = np.random.default_rng(3).integers(500, 1200, size=(37, 41)).astype(np.uint16)
    rank = round(percentile / 100.0 * (values.size - 1))
    assert nearest_rank(values, percentile) == float(np.partition(values.ravel(), rank)[rank])


def test_distinct_equals_unique() -> None:
    values = np.random.default_rng(4).integers(0, 30, size=(64, 80)).astype(np.uint16)[::2, ::3]
    assert np.array_equal(distinct(values), np.unique(values))
    assert distinct(np.array([], np.uint16)).size == 0


def test_blob_buffers_slice_each_value_and_keep_nulls() -> None:
    values = [b"abc", None, b"", b"\x00\x01" * 500, b"z"]
    for array in (pa.array(values, pa.binary()), pa.array(values, pa.large_binary())):
        # A sliced, chunked column: the offsets of the slice must be honoured.
        column = pa.chunked_array([array.slice(1), array.slice(0, 2)])
        got = [None if b is None else b.to_pybytes() for b in blob_buffers(column)]
        assert got == values[1:] + values[:2]


def test_blob_buffers_rejects_other_types() -> None:
    with pytest.raises(Exception, match="binary column"):
        blob_buffers(pa.array([1, 2]))


def test_binary_column_equals_pyarrow_array() -> None:
    values = [b"abc", None, b"", bytes(range(256)) * 40, None]
    built = binary_column(values)
    assert built.equals(pa.array(values, pa.binary()))
    assert built.null_count == 2
    assert binary_column([b"x", b"yz"]).null_count == 0
    assert len(binary_column([])) == 0


@pytest.mark.parametrize("size", [1, 2, 9, 10, 4097])
def test_the_median_height_by_counting_depths_equals_the_sorted_median(size: int) -> None:
    rng = np.random.default_rng(size)
    for spread in (1, 40, 3000):  # ties, a target's millimetres, far outliers
        depths = rng.integers(800, 800 + spread, size).astype(np.uint16)
        assert _median_height(depths, 1203.0) == median(height_m(depths, 1203.0))
