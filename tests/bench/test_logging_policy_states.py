"""`bench/logging_policy_states.py` at a tiny size: each number of its table recomputed from the lakes
it wrote, by a loop over the candidates (no SQL)."""

from __future__ import annotations

import math
from collections import defaultdict
from typing import TYPE_CHECKING

import pytest

from pickeval.lake import Lake
from tests.bench._scripts import load_script

if TYPE_CHECKING:
    from pathlib import Path
    from types import ModuleType


def _bench() -> ModuleType:
    return load_script("logging_policy_states")


def _by_hand(lake: Path, trap: float) -> dict[str, float]:
    """The picker's one-step truth and the traps, from the tables' rows."""
    opened = Lake(lake)
    truth = {
        (r["scene_id"], r["candidate_index"]): r["p_success"]
        for r in opened.table("candidate_truth").to_pylist()
    }
    items: dict[str, dict[int, tuple[float, float]]] = defaultdict(dict)  # scene -> item -> (score, truth)
    for c in opened.table("candidates").to_pylist():
        key = c["target_instance_id"]
        best = items[c["scene_id"]].get(key)
        if best is None or c["score"] > best[0]:
            items[c["scene_id"]][key] = (c["score"], truth[(c["scene_id"], c["candidate_index"])])
    picks = opened.table("picks", columns=["scene_id", "outcome_code"]).to_pylist()
    chosen, traps, with_trap, taken_with_trap = [], [], 0, 0
    for pick in picks:
        scene = items[pick["scene_id"]]
        picker = max(scene.values())[1]
        chosen.append(picker)
        n_traps = sum(t < trap for _, t in scene.values())
        traps.append(n_traps)
        with_trap += n_traps > 0
        taken_with_trap += n_traps > 0 and picker < trap
    n = len(picks)
    return {
        "scenes": n,
        "picker_truth": sum(chosen) / n,
        "traps": sum(traps) / n,
        "items": sum(len(items[p["scene_id"]]) for p in picks) / n,
        "picker_takes_trap": sum(t < trap for t in chosen) / n,
        "picker_takes_trap_when_present": taken_with_trap / with_trap if with_trap else math.nan,
        "logged_success": sum(p["outcome_code"] == "success" for p in picks) / n,
    }


def test_the_table_is_the_lakes_numbers(tmp_path: Path) -> None:
    bench = _bench()
    out = tmp_path / "table.md"
    args = ["--seeds", "3", "--scenes", "24", "--work", str(tmp_path / "w"), "--out", str(out)]
    assert bench.main(args) == 0
    lines = out.read_text().splitlines()
    body = [line for line in lines if line.startswith("| 3 |")]
    assert [line.split("|")[2].strip() for line in body] == ["uniform", "epsilon-greedy 0.1"]
    for k, line in enumerate(body):
        expected = _by_hand(tmp_path / "w" / f"{k}-3" / "lake", bench.TRAP)
        states = bench.log_states(tmp_path / "w" / f"{k}-3" / "lake")
        for name, value in expected.items():
            assert getattr(states, name) == pytest.approx(value, nan_ok=True), name
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[2] == str(expected["scenes"])
        assert cells[6] == f"{expected['picker_truth']:.3f}"
    difference = bench.log_states(tmp_path / "w" / "0-3" / "lake").picker_truth
    difference -= bench.log_states(tmp_path / "w" / "1-3" / "lake").picker_truth
    assert f"per seed: {difference:+.3f}; mean {difference:+.3f}" in out.read_text()


def test_the_paired_summary_is_mean_sd_and_standard_error() -> None:
    text = _bench().paired_summary([0.01, 0.03, 0.05])
    assert text.endswith("mean +0.030, sd 0.020, standard error 0.012 over 3 seeds")
