"""`bench/deep_latency.py`'s argument handling and its CUDA / bf16 path's refusals, on the CPU (the GPU
run itself is `bench/gpu_check.sh`'s)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from tests.bench._scripts import load_script

if TYPE_CHECKING:
    from types import ModuleType

torch = pytest.importorskip("torch")


def _bench() -> ModuleType:
    return load_script("deep_latency")


TINY = ["--config", "tiny", "--sizes", "32", "--batch", "2", "--repeats", "1", "--device", "cpu"]


def test_bad_arguments_are_refused_with_usage(capsys: pytest.CaptureFixture[str]) -> None:
    bench = _bench()
    for argv in (["--sizes", "96,x"], ["--batch", "0"], ["--device", "tpu"], ["--train-steps", "-1"]):
        with pytest.raises(SystemExit) as stopped:
            bench.parse_args(argv)
        assert stopped.value.code == 2
    assert "--sizes '96,x'" in capsys.readouterr().err
    args = bench.parse_args(["--no-bf16", "--sizes", "96,224", "--goal-ms", "60"])
    assert args.bf16 is False and args.size_list == [96, 224] and args.goal_ms == 60.0
    assert bench.parse_args([]).bf16 is None  # the config's own setting


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_asked_for_without_one_exits_2_with_the_reason(capsys: pytest.CaptureFixture[str]) -> None:
    assert _bench().main([*TINY[:-2], "--device", "cuda"]) == 2
    assert "no CUDA device" in capsys.readouterr().err


def test_a_tiny_run_reports_the_goal_and_exits_by_it(capsys: pytest.CaptureFixture[str]) -> None:
    bench = _bench()
    assert bench.main([*TINY, "--train-steps", "1", "--bf16", "--goal-ms", "1e9"]) == 0
    out = capsys.readouterr().out
    assert "float32" in out  # bf16 autocast is for CUDA only
    assert "goal: 3 modalities at 32 px, batch 2" in out and ": met" in out
    assert "samples/s" in out
    assert bench.main([*TINY, "--train-steps", "0", "--goal-ms", "1e-9"]) == 1
    assert "NOT met" in capsys.readouterr().out
