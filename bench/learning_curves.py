"""Issue 23's learning curves: shallow, deep and fused models on nested subsets of one lake's training
totes, each evaluated on the same test picks, with the ceiling beside.

    python bench/learning_curves.py [--sizes 3000,10000,30000] [--deep-sizes 3000,10000]
        [--kinds shallow,deep,fused] [--lake LAKE | --scenes N] [--work DIR] [--out curves.md]
        [--deep-config cpu-small] [--fused-config fused-cpu-small] [--shallow-config TOML]
        [--replicates 1000]

1. The lake: ``--lake`` (one with the features and the crops the deep configs read: a finetuning
   refuses a lake without them and names the ``pickeval features`` settings), or ``pickeval
   simulate`` (2 cells of ``item-cell`` at its seed, enough scenes for the largest size),
   ``ingest`` and ``features`` (with those crops) into ``--work``.
2. The split, fixed before any model trains: ``pickeval split --strategy tote`` with ``SHARES`` and
   ``SALT``. Its training totes are ordered by a salted hash of each tote (`_curves.tote_order`);
   the split ``curves-N`` holds the shortest prefix of that order with at least N picks as its train
   role, and the base split's validation and test roles unchanged: each smaller set lies inside
   every larger one, and every model early-stops on the same validation picks and is tested on the
   same test picks.
3. Per size: ``pickeval train shallow``; one in-domain pretraining (``train deep --stage
   pretrain``, on that size's training scenes) shared by deep and fused when their encoder and
   pretraining settings agree; ``train deep`` and ``train fused`` finetuned from it. The CPU seconds
   of each command are this process's and its reaped children's (the DataLoader workers' fork server
   is stopped after each command so that its time is counted).
4. Per size, one evaluation run on the test picks (the shallow model of that size as the baseline,
   so DeLong's p of deep and fused is paired against it; the picker and the oracle, the simulator's
   ``p_success``, beside). Every number of the table is read back from that run's stored
   ``evaluations`` rows; the slopes come from the stored ``predictions``, their intervals from a
   scene bootstrap of the test picks (training is not repeated: the spread over training seeds is
   not in them).

Settings are the constants below and the command line; nothing is chosen after a result is seen.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing.forkserver
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from _curves import (
    Fit,
    Point,
    cost_lines,
    crossing_lines,
    draw,
    fit_lines,
    fit_slopes,
    markdown_table,
    nested_subsets,
)
from _machine import cpu_seconds
from typer.main import get_command

from pickeval.cli import app
from pickeval.config import dumps_toml
from pickeval.evaluate.result import EvaluationOptions
from pickeval.evaluate.run import evaluate_models, read_run
from pickeval.lake import Lake
from pickeval.lake.results import read_result, write_partitioned
from pickeval.models.checkpoint import METADATA_FILE, read_checkpoint, read_checkpoint_training_picks
from pickeval.models.contract import labels_of
from pickeval.models.deep.config import DeepConfig, load_deep_config
from pickeval.models.predict import scores_of
from pickeval.schemas.results import SPLITS
from pickeval.splits import SplitRule, read_split, split_rule

if TYPE_CHECKING:
    from collections.abc import Sequence

CELL = "item-cell.toml"
CELLS = 2  # at the cell config's own seed: the fleet gives each cell a seed of its own
SHARES = (0.6, 0.15, 0.25)  # a larger test share than the default: every point's interval is on it
SALT = "learning-curves-1"
BASE_SPLIT = "curves"
BOOTSTRAP_SEED = 0
PICKS_PER_SCENE = 1.0  # item-cell executes one pick a scene
ISSUE_SIZES = (3_000, 10_000, 30_000)
EXTRAPOLATE_TO = ISSUE_SIZES[-1]  # what the slopes predict at the issue's largest size


@dataclass
class Curves:
    """The study's lake, working folder, the commands it ran and the timings of each training."""

    lake: Path
    work: Path
    replicates: int
    commands: list[str] = field(default_factory=list)
    timings: dict[str, dict[str, float]] = field(default_factory=dict)

    def cli(self, *args: str) -> None:
        """Run ``pickeval ARGS`` in this process as a user would; a nonzero exit stops the study."""
        self.commands.append("pickeval " + " ".join(args))
        code = get_command(app).main(args=list(args), prog_name="pickeval", standalone_mode=False)
        if code not in (None, 0):
            sys.exit(f"pickeval {' '.join(args)}: exit {code}")

    @property
    def timings_file(self) -> Path:
        return self.work / "timings.json"

    def timed(self, name: str, out: Path, *args: str) -> dict[str, float]:
        """Train ``out`` with ``pickeval ARGS`` (or reuse it, with the timing its first run recorded)."""
        if (out / METADATA_FILE).is_file() and name in self.timings:
            self.commands.append("(trained by an earlier run, its timing kept) pickeval " + " ".join(args))
            return self.timings[name]
        cpu, wall = cpu_seconds(), time.perf_counter()
        self.cli(*args)
        _stop_fork_server()
        self.timings[name] = {"cpu_s": cpu_seconds() - cpu, "wall_s": time.perf_counter() - wall}
        self.timings_file.write_text(json.dumps(self.timings, indent=1, sort_keys=True))
        return self.timings[name]


def _stop_fork_server() -> None:
    """Stop the fork server the DataLoader workers start from, and reap it: until it is reaped, the
    CPU time of the workers it reaped is counted nowhere. (A private method of the standard library,
    the one its own tests use; without it the workers' time is missing, not wrong.)"""
    server = multiprocessing.forkserver._forkserver
    stop = getattr(server, "_stop", None)
    if callable(stop):
        stop()


def _sizes(text: str) -> list[int]:
    try:
        sizes = sorted({int(s) for s in text.split(",") if s.strip()})
    except ValueError:
        sys.exit(f"--sizes {text!r}: give training picks as integers, e.g. 3000,10000,30000")
    if not sizes or sizes[0] < 1:
        sys.exit(f"--sizes {text!r}: give at least one positive size")
    return sizes


def build_lake(c: Curves, *, scenes: int) -> None:
    """Simulate, ingest and compute the expert features into ``c.lake`` (skipped when it exists)."""
    if (c.lake / "picks").is_dir():
        return
    logs = c.work / "logs"
    c.cli("simulate", "--config", CELL, "--cells", str(CELLS), "--scenes", str(scenes), "--out", str(logs),
          "--workers", str(CELLS))  # fmt: skip
    c.cli("ingest", str(logs), "--lake", str(c.lake), "--workers", "1")


def crops_for(c: Curves, configs: Sequence[DeepConfig]) -> None:
    """The expert features, and the crops every deep config reads (incremental: present rows stay)."""
    if not configs:
        c.cli("features", "--lake", str(c.lake), "--no-crops")
        return
    for size in sorted({cfg.finetune.crop_size for cfg in configs}):
        native = any("native" in cfg.finetune.modalities for cfg in configs if cfg.finetune.crop_size == size)
        c.cli(
            "features",
            "--lake",
            str(c.lake),
            "--crop-size",
            str(size),
            *(["--native-view"] if native else []),
        )


def write_subsets(c: Curves, sizes: Sequence[int]) -> dict[int, str]:
    """The base tote split and its nested ``curves-N`` splits (kept when present); split per size."""
    shares = ",".join(str(s) for s in SHARES)
    c.cli("split", "--lake", str(c.lake), "--name", BASE_SPLIT, "--strategy", "tote", "--shares", shares,
          "--salt", SALT)  # fmt: skip
    store = Lake(c.lake)
    base = read_split(store, BASE_SPLIT)
    train = base.filter(pc.field("role") == "train")
    try:
        subsets = nested_subsets(
            train.column("pick_id").to_pylist(), train.column("group_key").to_pylist(), sizes, salt=SALT
        )
    except ValueError as err:
        sys.exit(f"{c.lake}: {err}; simulate more scenes (--scenes) or ask for smaller --sizes")
    held = base.filter(pc.field("role") != "train")
    names = {}
    for size, picks in subsets.items():
        name = f"{BASE_SPLIT}-{size}"
        names[size] = name
        rows = pa.concat_tables([train.filter(pc.is_in(train["pick_id"], pa.array(picks))), held])
        # The base rule under its own salt: `pickeval split --name curves-N` by the base rule is refused
        # (another rule), so nothing extends the subset with the totes it leaves out.
        rule = SplitRule(**{**asdict(split_rule(store, BASE_SPLIT)), "salt": f"{SALT}|train-{size}"})
        rows = rows.set_column(
            rows.schema.get_field_index("split"), "split", pa.array([name] * rows.num_rows)
        )
        rows = rows.set_column(
            rows.schema.get_field_index("rule"), "rule", pa.array([rule.canonical()] * rows.num_rows)
        )
        existing = read_result(store, "splits", filter=pc.field("split") == name)
        if existing.num_rows:
            if sorted(existing.column("pick_id").to_pylist()) != sorted(rows.column("pick_id").to_pylist()):
                sys.exit(f"{c.lake}: split {name} holds other picks than this study's; remove its rows")
            continue
        with store.lock("learning curves: nested split"):
            write_partitioned(
                store, "splits", rows.select(SPLITS.names), prefix=f"split-{name}", key="pick_id"
            )
    return names


def _pretrain_key(config: DeepConfig) -> str:
    return json.dumps([config.seed, dumps_toml(config.encoder), dumps_toml(config.pretrain)])


def train_size(
    c: Curves,
    size: int,
    splits: dict[int, str],
    kinds: Sequence[str],
    configs: dict[str, str],
    deep: dict[str, DeepConfig],
    *,
    pretrain_size: int,
) -> dict[str, tuple[Path, dict[str, float], float | None]]:
    """Train every kind at one size; per kind its checkpoint, timing and shared pretraining CPU s.
    The pretraining sees the training scenes of ``pretrain_size``: this size, or a smaller one (inside
    it) when one pretraining serves every size."""
    split = splits[size]
    models = c.work / "models"
    models.mkdir(parents=True, exist_ok=True)
    out: dict[str, tuple[Path, dict[str, float], float | None]] = {}
    if "shallow" in kinds:
        path = models / f"shallow-{size}"
        extra = ["--config", configs["shallow"]] if configs.get("shallow") else []
        timing = c.timed(path.name, path, "train", "shallow", "--lake", str(c.lake), "--split", split,
                         "--out", str(path), *extra)  # fmt: skip
        out["shallow"] = (path, timing, None)
    pretrained: dict[str, tuple[Path, dict[str, float]]] = {}
    for kind in (k for k in ("deep", "fused") if k in kinds):
        key = _pretrain_key(deep[kind])
        if key not in pretrained:
            pre = models / f"pretrain-{kind}-{pretrain_size}"
            timing = c.timed(pre.name, pre, "train", "deep", "--lake", str(c.lake), "--split",
                             splits[pretrain_size], "--out", str(pre), "--config", configs[kind],
                             "--stage", "pretrain")  # fmt: skip
            pretrained[key] = (pre, timing)
        pre, pre_timing = pretrained[key]
        path = models / f"{kind}-{size}"
        timing = c.timed(path.name, path, "train", kind, "--lake", str(c.lake), "--split", split,
                         "--out", str(path), "--config", configs[kind], "--stage", "finetune",
                         "--pretrained", str(pre))  # fmt: skip
        total = {"cpu_s": timing["cpu_s"], "wall_s": timing["wall_s"] + pre_timing["wall_s"]}
        out[kind] = (path, total, pre_timing["cpu_s"])
    return out


def evaluate_size(
    c: Curves, size: int, split: str, trained: dict[str, tuple[Path, dict[str, float], float | None]]
) -> tuple[list[Point], dict[str, float], tuple[float, float, float]]:
    """One evaluation run of the size's models on the test picks, read back from its stored rows:
    the points, the picker's AUC and the ceiling (AUC with its scene-bootstrap interval)."""
    store = Lake(c.lake)
    baseline: Path | str = trained["shallow"][0] if "shallow" in trained else "picker"
    others = [path for kind, (path, _, _) in trained.items() if kind != "shallow"]
    run = evaluate_models(
        store,
        [*others, "oracle", *(["picker"] if baseline != "picker" else [])],
        baseline=baseline,
        split=split,
        role="test",
        options=EvaluationOptions(n_replicates=c.replicates, seed=BOOTSTRAP_SEED),
    )
    names = " ".join(f"--models {m}" for m in [*others, "oracle", "picker"] if m != baseline)
    c.commands.append(f"pickeval evaluate --lake {c.lake} --split {split} --baseline {baseline} {names}")
    rows = read_run(store, run.run_id).filter(pc.field("slice_column") == "").to_pylist()

    def stored(model_id: str, metric: str, method: str) -> dict[str, float]:
        (row,) = [r for r in rows if (r["model_id"], r["metric"], r["method"]) == (model_id, metric, method)]
        return dict(row)

    points = []
    for kind, (path, timing, pre_cpu) in trained.items():
        model_id = read_checkpoint(path).content_hash
        picks = read_checkpoint_training_picks(path).train
        labels, _, _ = labels_of(store, sorted(picks))
        boot = stored(model_id, "auc", "scene_bootstrap")
        p = (
            None
            if kind == "shallow" or baseline == "picker"
            else stored(model_id, "delong_p", "delong_paired")["value"]
        )
        points.append(
            Point(
                kind,
                size,
                len(picks),
                int((~labels).sum()),
                model_id,
                stored(model_id, "auc", "delong")["value"],
                boot["low"],
                boot["high"],
                p,
                timing["cpu_s"],
                pre_cpu,
                timing["wall_s"],
            )
        )
    oracle = stored("oracle", "auc", "scene_bootstrap")
    ceiling = (stored("oracle", "auc", "delong")["value"], oracle["low"], oracle["high"])
    return points, {"picker": stored("picker", "auc", "delong")["value"], "n": float(run.n),
                    "failures": float(run.n_failure)}, ceiling  # fmt: skip


def slopes(c: Curves, points: Sequence[Point], split: str) -> dict[str, Fit]:
    """The log-linear fits from the stored predictions of the test picks."""
    store = Lake(c.lake)
    test = [str(p) for p in read_split(store, split, role="test").column("pick_id").to_pylist()]
    labels, _, scenes = labels_of(store, test)
    curves = {}
    for kind in ("shallow", "deep", "fused"):
        mine = sorted((p for p in points if p.kind == kind), key=lambda p: p.n_train)
        if not mine:
            continue
        columns = []
        for p in mine:
            scores = scores_of(store, p.model_id, test)
            columns.append([scores[t] for t in test])
        curves[kind] = ([p.n_train for p in mine], np.array(columns, dtype=np.float64).T)
    return fit_slopes(
        labels, scenes, curves, at=EXTRAPOLATE_TO, n_replicates=c.replicates, seed=BOOTSTRAP_SEED
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="3000,10000,30000", help="training picks per point")
    parser.add_argument("--deep-sizes", default="", help="sizes of deep and fused (default: --sizes)")
    parser.add_argument("--kinds", default="shallow,deep,fused")
    parser.add_argument("--lake", type=Path, help="a lake with features and crops (default: build one)")
    parser.add_argument("--scenes", type=int, default=0, help="scenes per cell to simulate (default: enough)")
    parser.add_argument("--work", type=Path, default=Path("learning-curves"))
    parser.add_argument("--out", type=Path, default=Path("learning-curves.md"))
    parser.add_argument("--deep-config", default="cpu-small")
    parser.add_argument("--fused-config", default="fused-cpu-small")
    parser.add_argument(
        "--shallow-config", default="", help="TOML of the shallow model (default: its defaults)"
    )
    parser.add_argument("--replicates", type=int, default=1000)
    parser.add_argument(
        "--shared-pretraining",
        action="store_true",
        help="pretrain once, on the smallest deep size's training scenes (inside every larger set)",
    )
    args = parser.parse_args(argv)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    if not kinds or set(kinds) - {"shallow", "deep", "fused"}:
        sys.exit(f"--kinds {args.kinds!r}: choose from shallow, deep, fused")
    sizes = _sizes(args.sizes)
    deep_sizes = _sizes(args.deep_sizes) if args.deep_sizes else sizes
    every = sorted(set(sizes) | (set(deep_sizes) if {"deep", "fused"} & set(kinds) else set()))
    configs = {"shallow": args.shallow_config, "deep": args.deep_config, "fused": args.fused_config}
    deep = {k: load_deep_config(configs[k]) for k in ("deep", "fused") if k in kinds}
    started = time.perf_counter()
    args.work.mkdir(parents=True, exist_ok=True)
    c = Curves(lake=args.lake or args.work / "lake", work=args.work, replicates=args.replicates)
    if c.timings_file.is_file():
        c.timings = json.loads(c.timings_file.read_text())
    if args.lake is None:
        needed = args.scenes or math.ceil(max(every) / SHARES[0] / PICKS_PER_SCENE * 1.15 / CELLS)
        build_lake(c, scenes=needed)
        crops_for(c, list(deep.values()))
    splits = write_subsets(c, every)
    trained: dict[int, dict[str, tuple[Path, dict[str, float], float | None]]] = {n: {} for n in every}
    # Every shallow point first, then the deep kinds smallest first: the cheap curve is whole even
    # when a long deep run has to be stopped.
    for group in (["shallow"], [k for k in kinds if k != "shallow"]):
        for size in every:
            mine = [k for k in group if k in kinds and size in (sizes if k == "shallow" else deep_sizes)]
            pretrain_size = min(deep_sizes) if args.shared_pretraining else size
            trained[size] |= train_size(c, size, splits, mine, configs, deep, pretrain_size=pretrain_size)
    points: list[Point] = []
    extra: dict[str, float] = {}
    ceiling = (math.nan, math.nan, math.nan)
    for size in every:
        found, extra, ceiling = evaluate_size(c, size, splits[size], trained[size])
        points += found
    fits = slopes(c, points, splits[every[0]])
    seconds = time.perf_counter() - started
    figures = draw(points, ceiling, extra["picker"], args.out)
    asked = sorted({*ISSUE_SIZES, *sizes, *deep_sizes})
    text = report(c, points, fits, ceiling, extra, seconds, figures, asked=asked)
    args.out.write_text(text)
    args.out.with_suffix(".json").write_text(
        json.dumps(
            {
                "points": [asdict(p) for p in points],
                "fits": {k: asdict(f) for k, f in fits.items()},
                "ceiling": ceiling,
                "picker": extra["picker"],
                "seconds": seconds,
            },
            indent=1,
        )
    )
    print(text)
    return 0


def report(
    c: Curves,
    points: Sequence[Point],
    fits: dict[str, Fit],
    ceiling: tuple[float, float, float],
    extra: dict[str, float],
    seconds: float,
    figures: Sequence[Path],
    *,
    asked: Sequence[int],
) -> str:
    lines = [
        f"Learning curves on {c.lake}: test AUC on {int(extra['n'])} test picks ({int(extra['failures'])} "
        f"failures) of a tote split (shares {SHARES}, salt {SALT}), DeLong's AUC with the 95 % "
        f"scene-bootstrap interval ({c.replicates} replicates); training CPU seconds of each command "
        "(finetuning alone for deep and fused; their shared pretraining beside); run time "
        f"{seconds:,.0f} s.",
        "",
        markdown_table(points, ceiling, extra["picker"]),
        *[f"- {line}" for line in crossing_lines(points, fits)],
        *[f"- {line}" for line in fit_lines(fits, ceiling[0])],
        *[f"- {line}" for line in cost_lines(points, asked, train_share=SHARES[0])],
        "",
        "Slope intervals resample the test scenes only (the models are not retrained), so they leave out "
        "the spread over training seeds and subsets.",
        "",
        "Figure: " + ", ".join(str(p) for p in figures),
        "",
        "Commands:",
        "",
        *[f"    {cmd}" for cmd in c.commands],
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
