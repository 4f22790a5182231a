"""`bench/learning_curves.py` end to end at a tiny size (2 sizes, shallow and fused on the ``tiny``
config): the table's shape, the nesting of its training sets, and every number read back from what
the run stored (its evaluation rows, predictions and checkpoints); and its arithmetic on cases built
here."""

from __future__ import annotations

import json
import math
import multiprocessing
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow.compute as pc
import pytest

from pickeval.lake import Lake
from pickeval.lake.results import read_result
from pickeval.metrics.ranking import roc_auc_score
from pickeval.models.checkpoint import read_checkpoint, read_checkpoint_training_picks
from pickeval.models.contract import labels_of
from pickeval.models.predict import scores_of
from pickeval.splits import read_split
from tests.bench._scripts import load_script

if TYPE_CHECKING:
    from types import ModuleType

SIZES = (40, 80)
Run = tuple["ModuleType", Path, list[str], dict[str, object]]


_load = load_script


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    pytest.importorskip("torch")
    bench = _load("learning_curves")
    root = tmp_path_factory.mktemp("curves")
    fast = root / "shallow.toml"  # the suite's quick shallow settings (tests.support.model_lake.FAST)
    fast.write_text("early_stopping_rounds = 20\nn_estimators = 300\nlearning_rate = 0.1\n")
    out = root / "curves.md"
    args = ["--sizes", ",".join(map(str, SIZES)), "--kinds", "shallow,fused", "--scenes", "150"]
    args += ["--deep-config", "tiny", "--fused-config", "tiny", "--shallow-config", str(fast)]
    args += ["--replicates", "40", "--work", str(root / "w"), "--out", str(out)]
    assert bench.main(args) == 0
    return bench, root / "w", out.read_text().splitlines(), json.loads(out.with_suffix(".json").read_text())


def _table(lines: list[str]) -> list[list[str]]:
    start = next(i for i, line in enumerate(lines) if line.startswith("| kind |"))
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def test_the_table_has_a_row_per_model_and_the_picker(run: Run) -> None:
    _, _, lines, _ = run
    table = _table(lines)
    assert len(table[0]) == 9 and all(len(r) == 9 for r in table)
    body = table[2:]
    assert [r[0] for r in body] == ["shallow", "shallow", "fused", "fused", "engineered picker"]
    assert any(line.startswith("- fused - shallow, test AUC:") for line in lines)
    assert any(line.startswith("- fused: slope") and "not measured" in line for line in lines)


def test_the_training_sets_are_nested_whole_totes_and_share_validation_and_test(run: Run) -> None:
    _, work, _, _ = run
    lake = Lake(work / "lake")
    base = read_split(lake, "curves")
    small, large = (read_split(lake, f"curves-{n}") for n in SIZES)
    train = [set(s.filter(pc.field("role") == "train").column("pick_id").to_pylist()) for s in (small, large)]
    assert len(train[0]) >= SIZES[0] and len(train[1]) >= SIZES[1]
    assert train[0] < train[1] <= set(base.filter(pc.field("role") == "train").column("pick_id").to_pylist())
    for role in ("validation", "test"):
        want = sorted(base.filter(pc.field("role") == role).column("pick_id").to_pylist())
        for split in (small, large):
            assert sorted(split.filter(pc.field("role") == role).column("pick_id").to_pylist()) == want
    # whole totes: every tote of a subset has all of its training picks in it
    keys = dict(zip(base.column("pick_id").to_pylist(), base.column("group_key").to_pylist(), strict=True))
    for subset in train:
        totes = {keys[p] for p in subset}
        assert subset == {p for p, k in keys.items() if k in totes}
    for kind in ("shallow", "fused"):
        picks = [read_checkpoint_training_picks(work / "models" / f"{kind}-{n}").train for n in SIZES]
        assert picks == train


def test_every_number_is_the_stored_rows_of_the_run(run: Run) -> None:
    _, work, lines, data = run
    lake = Lake(work / "lake")
    body = _table(lines)[2:]
    points = data["points"]
    assert isinstance(points, list)
    by_row = {(r[0], r[1]): r for r in body}
    test = [str(p) for p in read_split(lake, "curves", role="test").column("pick_id").to_pylist()]
    labels, _, _ = labels_of(lake, test)
    for point in points:
        path = work / "models" / f"{point['kind']}-{point['size']}"
        model_id = read_checkpoint(path).content_hash
        assert point["model_id"] == model_id
        train = read_checkpoint_training_picks(path).train
        failures = int((~labels_of(lake, sorted(train))[0]).sum())
        row = by_row[(point["kind"], f"{len(train):,} ({failures})")]
        stored = read_result(lake, "evaluations", filter=pc.field("split") == f"curves-{point['size']}")
        stored = stored.filter((pc.field("model_id") == model_id) & (pc.field("slice_column") == ""))
        auc = stored.filter((pc.field("metric") == "auc") & (pc.field("method") == "delong"))
        boot = stored.filter((pc.field("metric") == "auc") & (pc.field("method") == "scene_bootstrap"))
        assert row[2] == f"{auc['value'][0].as_py():.3f}"
        assert row[3] == f"{boot['low'][0].as_py():.3f}-{boot['high'][0].as_py():.3f}"
        scores = scores_of(lake, model_id, test)
        assert math.isclose(
            roc_auc_score(labels, np.array([scores[t] for t in test])), auc["value"][0].as_py()
        )
        if point["kind"] == "fused":
            p = stored.filter(pc.field("metric") == "delong_p")["value"][0].as_py()
            assert row[4] == f"{p:.3g}"
            # its pretraining's CPU seconds (a tiny pretraining on an idle machine rounds to "0")
            assert point["pretrain_cpu_s"] > 0 and row[6] == f"{point['pretrain_cpu_s']:.0f}"
        assert float(row[5]) == pytest.approx(point["train_cpu_s"], abs=0.5) and point["train_cpu_s"] > 0
    oracle = read_result(lake, "evaluations", filter=pc.field("model_id") == "oracle")
    oracle = oracle.filter((pc.field("metric") == "auc") & (pc.field("method") == "delong"))
    assert {f"{v:.3f}" for v in oracle["value"].to_pylist()} == {r[8].split(" ")[0] for r in body}
    fits = data["fits"]
    assert isinstance(fits, dict)
    for kind, fit in fits.items():
        mine = sorted((p for p in points if p["kind"] == kind), key=lambda p: p["n_train"])
        slope = np.polyfit(np.log10([p["n_train"] for p in mine]), [p["auc"] for p in mine], 1)[0]
        assert fit["slope"] == pytest.approx(slope) and fit["slope_low"] <= fit["slope_high"]


def test_the_figure_is_written(run: Run, tmp_path: Path) -> None:
    _, _, lines, _ = run
    figure = next(line for line in lines if line.startswith("Figure: ")).removeprefix("Figure: ").split(", ")
    png, svg = (Path(p) for p in figure)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "training picks (log scale)" in svg.read_text()


def _burn(seconds: float) -> None:
    started = time.process_time()
    while time.process_time() - started < seconds:
        pass


def test_a_fork_server_child_s_cpu_time_is_counted_once_the_server_is_stopped() -> None:
    """The DataLoader workers of a deep training are children of the fork server, not of the run:
    their CPU time reaches the run's count only when the server is stopped and reaped."""
    bench = _load("learning_curves")
    machine = _load("_machine")
    before = machine.cpu_seconds()
    child = multiprocessing.get_context("forkserver").Process(target=_burn, args=(0.5,))
    child.start()
    child.join()
    bench._stop_fork_server()
    assert machine.cpu_seconds() - before >= 0.45


# --- the arithmetic, on cases built here ------------------------------------------------------------


def _curves() -> ModuleType:
    return _load("_curves")


def test_subsets_are_nested_prefixes_of_whole_totes() -> None:
    curves = _curves()
    picks = [f"p{k}" for k in range(60)]
    totes = [f"t{k // 6}" for k in range(60)]  # ten totes of six picks
    subsets = curves.nested_subsets(picks, totes, [7, 20, 60], salt="s")
    assert [len(subsets[n]) for n in (7, 20, 60)] == [12, 24, 60]
    assert set(subsets[7]) < set(subsets[20]) < set(subsets[60])
    with pytest.raises(ValueError, match="61 training picks asked, the split's train role holds 60"):
        curves.nested_subsets(picks, totes, [61], salt="s")
    other = curves.nested_subsets(picks, totes, [7], salt="another salt")
    assert curves.tote_order(totes, salt="s") != curves.tote_order(totes, salt="another salt")
    assert len(other[7]) == 12


def _point(curves: ModuleType, kind: str, n: int, auc: float) -> Any:
    return curves.Point(kind, n, n, n // 10, f"{kind}-{n}", auc, auc - 0.05, auc + 0.05, None, 1.0, None, 1.0)


def test_a_crossing_is_located_between_the_sizes_where_the_difference_changes_sign() -> None:
    curves = _curves()
    points = [_point(curves, "shallow", n, a) for n, a in ((100, 0.70), (1000, 0.72), (10000, 0.73))]
    points += [_point(curves, "deep", n, a) for n, a in ((100, 0.60), (1000, 0.70), (10000, 0.80))]
    (measured, *_) = curves.crossing_lines(points, {})
    assert "they cross near" in measured
    at = float(measured.split("they cross near ")[1].split(" ")[0].replace(",", ""))
    assert 1000 < at < 10000
    flat = [p for p in points if p.kind == "shallow"] + [_point(curves, "deep", 100, 0.5)]
    assert "measured at one size only" in curves.crossing_lines(flat, {})[0]
    below = [p for p in points if p.kind == "shallow"]
    below += [_point(curves, "deep", n, 0.5) for n in (100, 1000, 10000)]
    assert (
        "do not cross within 100-10,000 training picks (deep stays below)"
        in curves.crossing_lines(below, {})[0]
    )


def test_an_extrapolation_past_the_ceiling_says_the_line_cannot_hold() -> None:
    curves = _curves()
    fit = curves.Fit("deep", 0.2, 0.1, 0.3, 0.0, 30_000, 0.95, 0.9, 1.0)
    (line,) = curves.fit_lines({"deep": fit}, 0.93)
    assert "not measured" in line and "above the ceiling (0.930)" in line
    (line,) = curves.fit_lines({"deep": fit}, 0.97)
    assert "ceiling" not in line
