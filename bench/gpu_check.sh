#!/usr/bin/env bash
# The deep model's GPU figures (issue 23, item 5) on a CUDA machine, within 10 minutes all told:
#
#   bench/gpu_check.sh [LAKE]
#
# 1. the environment: the GPU (nvidia-smi) and whether this torch sees CUDA (exit 2 when not);
# 2. bench/deep_latency.py --config base: the pick-success network at 224 px, batch 128, bf16
#    autocast, 1 / 2 / 3 modalities, compiled, against the goal of 60 ms for 3 modalities on an H100
#    (the paper's A10G: 687 ms), and the training throughput of base (model alone);
# 3. a short finetune of the base config (ViT-B/16, 224 px, from random weights: a pretraining at
#    this scale does not fit the budget) on LAKE's split "default", or, without LAKE, on a lake this
#    script simulates (2 item cells x 150 scenes, 224-px crops and the native view): samples/s,
#    validation AUC and the run's seconds.
#
# Every step runs under `timeout`; the budgets add up to 570 s. PYTHON (default .venv/bin/python)
# and PICKEVAL (default .venv/bin/pickeval) name the interpreter and the command.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
PICKEVAL=${PICKEVAL:-.venv/bin/pickeval}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/gpu-check.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
started=$(date +%s)
step() { echo; echo "== $1 (at $(( $(date +%s) - started )) s)"; }

step "environment"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || echo "nvidia-smi: not found"
timeout 60 "$PYTHON" - <<'PY'
import sys
import torch
print(f"torch {torch.__version__}, CUDA build {torch.version.cuda}, available {torch.cuda.is_available()}")
if not torch.cuda.is_available():
    sys.exit("this torch sees no CUDA device: install a CUDA build of torch (pickeval[deep]) and rerun")
print(f"device {torch.cuda.get_device_name()}, bf16 {torch.cuda.is_bf16_supported()}")
PY

step "latency: base config, 224 px, batch 128, bf16, compiled"
latency=0
timeout 170 "$PYTHON" bench/deep_latency.py --config base --device cuda --bf16 --compile \
    --sizes 224 --batch 128 --repeats 10 --train-steps 10 --goal-ms 60 || latency=$?

step "finetune: base config, short"
LAKE=${1:-}
if [ -z "$LAKE" ]; then
    LAKE=$WORK/lake
    timeout 200 bash -c "
        set -euo pipefail
        '$PICKEVAL' simulate --config item-cell.toml --cells 2 --scenes 150 --out '$WORK/logs' >/dev/null
        '$PICKEVAL' ingest '$WORK/logs' --lake '$LAKE' >/dev/null
        '$PICKEVAL' features --lake '$LAKE' --crop-size 224 --native-view --workers 8 >/dev/null
        '$PICKEVAL' split --lake '$LAKE' >/dev/null
    "
    echo "simulated lake: 2 cells x 150 scenes (at $(( $(date +%s) - started )) s)"
fi
timeout 200 "$PYTHON" - "$LAKE" "$WORK/deep-base" <<'PY'
import sys
import time

from pickeval.models.deep.config import load_deep_config
from pickeval.models.deep.train import train_deep

lake, out = sys.argv[1], sys.argv[2]
config = load_deep_config(
    "base",
    overrides={"finetune.init": "random", "finetune.epochs": 2, "finetune.max_steps": 60, "workers": 8},
)
started = time.monotonic()
model = train_deep(lake, split="default", out=out, config=config)
meta = model.meta  # type: ignore[union-attr]
print(
    f"finetuned {meta.name} on {meta.run['device']}: {meta.extra['steps']} steps of "
    f"{config.finetune.batch_size}, {meta.run['train_samples_per_s']} samples/s, validation AUC "
    f"{meta.validation['auc']:.3f} on {int(meta.validation['n'])} picks, {time.monotonic() - started:.0f} s"
)
PY
step "done"
exit "$latency"
