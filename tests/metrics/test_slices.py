from __future__ import annotations

import numpy as np
import pytest
from sklearn import metrics as skm

from pickeval.metrics import delong, slice_metrics


def test_each_slice_gets_its_own_auc_and_small_slices_none() -> None:
    rng = np.random.default_rng(0)
    n = 300
    slices = np.array(["box", "bag", "tiny"])[rng.choice(3, n, p=[0.45, 0.45, 0.1])]
    y = rng.random(n) < 0.5
    s = np.round(rng.random(n) + 0.5 * y, 1)
    # Make "tiny" have exactly 9 failures: one short of the default minimum.
    tiny = np.flatnonzero(slices == "tiny")
    y[tiny] = True
    y[tiny[:9]] = False
    results = {r.value: r for r in slice_metrics(y, s, slices)}
    assert list(results) == ["bag", "box", "tiny"]
    for name in ("bag", "box"):
        r = results[name]
        members = slices == name
        assert r.status == "ok"
        assert (r.n, r.n_success, r.n_failure) == (members.sum(), y[members].sum(), (~y[members]).sum())
        assert r.auc == pytest.approx(skm.roc_auc_score(y[members], s[members]), abs=1e-12)
        expected = delong(y[members], s[members])
        assert (r.low, r.high, r.variance) == (expected.low, expected.high, expected.variance)
    small = results["tiny"]
    assert small.status == "too_small"
    assert (small.auc, small.low, small.high, small.variance) == (None, None, None, None)
    assert small.n_failure == 9
    relaxed = {r.value: r for r in slice_metrics(y, s, slices, min_negatives=9)}
    assert relaxed["tiny"].status == "ok"
    assert relaxed["tiny"].auc is not None


def test_min_positives_and_delong_minimum() -> None:
    y = np.array([1, 0, 0, 0, 1, 1, 0, 0])
    s = np.arange(8.0)
    slices = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    by_value = {r.value: r for r in slice_metrics(y, s, slices, min_positives=0, min_negatives=0)}
    assert by_value[0].status == "too_small"  # a single success: no DeLong variance
    assert by_value[1].status == "ok"
    assert slice_metrics(y, s, slices, min_positives=3, min_negatives=0)[1].status == "too_small"


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="one slice label per pick"):
        slice_metrics([0, 1], [0.1, 0.2], ["a"])
    with pytest.raises(ValueError, match="min_positives"):
        slice_metrics([0, 1], [0.1, 0.2], ["a", "a"], min_positives=-1)
