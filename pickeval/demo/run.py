"""The main job as a library function: `demo` runs every step on the bundled item cell.

Two item cells are simulated, their logs ingested, features and crops computed, the failure rate per
item class queried in SQL; the picks are split by totes (blocks of time when quick), the models of
`DEMO_MODELS` trained, evaluated beside the engineered picker (the baseline) and the cell's ceiling
on the test picks, and the comparison report written. The result holds what every step produced and
the verdict of each trained model against the picker; the size of the full run is planned in
`pickeval.demo.plan`. ``on_step`` hears each step start and end (``pickeval demo`` prints them);
``progress`` gets one child bar per step.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeAlias

import pyarrow as pa

from pickeval.demo.folder import claim_folder
from pickeval.demo.plan import FULL, LEVEL, QUICK, DemoPlan
from pickeval.demo.verdict import Verdict, verdicts_of
from pickeval.engine import NULL_PROGRESS, Progress
from pickeval.errors import ConfigError, LogReadError
from pickeval.evaluate import EvaluationOptions, EvaluationRun, evaluate_models
from pickeval.features import FeatureConfig, FeatureRunReport, compute_features
from pickeval.ingest import IngestOptions, IngestReport, ingest
from pickeval.lake import Lake
from pickeval.reports import build_report, write_report
from pickeval.schemas.tabular import Tabular
from pickeval.sim import CellSummary, fleet_configs, load_cell_config, simulate
from pickeval.splits import SplitReport, make_split
from pickeval.sql import connect_sql

if TYPE_CHECKING:
    from collections.abc import Callable

    from pickeval.reports.content import Report

__all__ = ["DEMO_MODELS", "STEPS", "DemoModel", "DemoResult", "DemoStep", "TrainedModel", "demo"]

STEPS = 8
PLANNED_MODEL = "shallow"  # the model of the planned comparison (`pickeval.demo.plan`)
CLASS_QUERY = "SELECT * FROM failure_rate_by_class()"


@dataclass(frozen=True)
class TrainedModel:
    """A model the demo trained (``checkpoint``), or skipped (``skipped`` says what it needs)."""

    name: str
    checkpoint: Path | None
    skipped: str = ""


StepResult: TypeAlias = (
    "list[CellSummary] | IngestReport | FeatureRunReport | pa.Table | SplitReport | TrainedModel "
    "| EvaluationRun | Report"
)


@dataclass(frozen=True)
class DemoStep:
    """Step ``number`` of `STEPS`: starting (``result`` None) or done, with what it produced."""

    number: int
    title: str
    result: StepResult | None = None


@dataclass(frozen=True)
class DemoModel:
    """A model the demo trains: ``train(lake, plan, out, progress)`` writes the checkpoint folder
    ``out``; ``missing()`` names what to install when its optional dependencies are absent."""

    name: str
    train: Callable[[Lake, DemoPlan, Path, Progress], None]
    missing: Callable[[], str] = lambda: ""


def _train_shallow(lake: Lake, plan: DemoPlan, out: Path, progress: Progress) -> None:
    from pickeval.models import train_shallow

    progress.start(None, "train shallow")
    train_shallow(lake, split=plan.split_name, out=out, config=plan.shallow)
    progress.finish("done")


def _train_deep(lake: Lake, plan: DemoPlan, out: Path, progress: Progress) -> None:
    from pickeval.models.deep import load_deep_config, train_deep

    # The full run's cpu-small pretrains in-domain on the split's training scenes, then finetunes on
    # the crops the demo computed (its schedule shortened in the plan); tiny resizes those crops.
    config = load_deep_config(
        plan.deep_config,
        overrides={**dict(plan.deep_overrides), "finetune.crop_size": plan.crop_size},
        overrides_origin="pickeval demo",
    )
    train_deep(lake, split=plan.split_name, out=out, config=config, progress=progress)


def _deep_missing() -> str:
    if importlib.util.find_spec("torch") is None or importlib.util.find_spec("safetensors") is None:
        return "torch and safetensors: pip install 'pickeval[deep]'"
    return ""


DEMO_MODELS: tuple[DemoModel, ...] = (
    DemoModel(PLANNED_MODEL, _train_shallow),
    DemoModel("deep", _train_deep, _deep_missing),
)
"""The trained models of the demo, in report order; every checkpoint they write goes to evaluation
and report (a further model kind is one more entry)."""


@dataclass(frozen=True)
class DemoResult(Tabular):
    """What every step of the demo produced, the verdicts and the report's paths."""

    out: Path
    logs: Path
    lake: Path
    plan: DemoPlan
    cells: tuple[CellSummary, ...]
    ingest: IngestReport
    features: FeatureRunReport
    failure_by_class: pa.Table  # `failure_rate_by_class()` of the SQL views
    split: SplitReport
    models: tuple[TrainedModel, ...]
    run: EvaluationRun
    report: Report
    report_html: Path
    report_md: Path
    verdicts: tuple[Verdict, ...]  # each trained model against the picker, the planned one first
    seconds: float

    @property
    def verdict(self) -> Verdict | None:
        """The planned comparison: the shallow model against the picker."""
        return next((v for v in self.verdicts if v.planned), None)

    def to_arrow(self) -> pa.Table:
        """One row per verdict: model, baseline, outcome, AUCs, difference and interval, p, level."""
        return pa.Table.from_pylist(
            [
                {
                    "model": v.model,
                    "baseline": v.baseline,
                    "outcome": v.outcome,
                    "auc": v.auc,
                    "baseline_auc": v.baseline_auc,
                    "auc_difference": v.difference,
                    "low": v.low,
                    "high": v.high,
                    "p_value": v.p_value,
                    "level": v.level,
                    "planned": v.planned,
                    "planned_power": v.planned_power,
                    "test_picks": v.test_picks,
                    "test_failures": v.test_failures,
                }
                for v in self.verdicts
            ],
            schema=_VERDICTS,
        )


_VERDICTS = pa.schema(
    [
        ("model", pa.string()),
        ("baseline", pa.string()),
        ("outcome", pa.string()),
        ("auc", pa.float64()),
        ("baseline_auc", pa.float64()),
        ("auc_difference", pa.float64()),
        ("low", pa.float64()),
        ("high", pa.float64()),
        ("p_value", pa.float64()),
        ("level", pa.float64()),
        ("planned", pa.bool_()),
        ("planned_power", pa.float64()),
        ("test_picks", pa.int64()),
        ("test_failures", pa.int64()),
    ]
)


def _cores() -> int:
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity is not None else os.cpu_count() or 1


def plan_of(*, quick: bool = False, scenes: int | None = None) -> DemoPlan:
    """The plan `demo` runs: `FULL` or `QUICK`, with ``scenes`` per cell when given."""
    plan = QUICK if quick else FULL
    if scenes is None:
        return plan
    if scenes < plan.min_scenes:
        grouped = "blocks of time" if plan.rule.strategy == "block" else "totes"
        msg = (
            f"--scenes {scenes}: at least {plan.min_scenes}{' with --quick' if quick else ''}; fewer leave "
            f"the {plan.rule.strategy} split too few {grouped} for three roles"
        )
        raise ConfigError(msg)
    return plan.with_scenes(scenes)


def demo(
    out: Path | str = "demo-out",
    *,
    quick: bool = False,
    scenes: int | None = None,
    workers: int | None = None,
    progress: Progress = NULL_PROGRESS,
    on_step: Callable[[DemoStep], None] | None = None,
) -> DemoResult:
    """Run the main job into ``out`` (logs/, lake/, models/, report.html and report.md there).

    ``quick``: the same path on a few hundred scenes; ``scenes`` per cell overrides the plan's (the
    planned power then no longer holds: `DemoPlan.power` says what the size gives); ``workers``
    (default: the cores this process may use) run the cells, the ingest and the features. Run again
    on the same folder: the same logs are simulated and skipped by the ingest, the models retrained,
    and the same evaluation found stored. Any other non-empty ``out`` is refused before the first
    step (`pickeval.demo.folder`)."""
    started = time.monotonic()
    plan = plan_of(quick=quick, scenes=scenes)
    cores = workers if workers is not None else _cores()
    if cores < 1:
        msg = f"workers = {cores}: give at least 1"
        raise ConfigError(msg)
    out = Path(out)
    claim_folder(out, plan)
    logs, lake_dir = out / "logs", out / "lake"
    tell = on_step or (lambda step: None)

    def begin(number: int, title: str) -> Progress:
        tell(DemoStep(number, title))
        return progress.child(f"{number}/{STEPS} {title}")

    configs = fleet_configs([load_cell_config("item-cell.toml")], cells=plan.cells)
    bar = begin(1, f"simulate {len(configs)} cells x {plan.scenes:,} scenes into {logs}")
    if logs.exists():
        shutil.rmtree(logs)  # the demo owns its folder: the same seeds write the same logs again
    summaries = simulate(configs, logs, scenes=plan.scenes, workers=min(cores, len(configs)), progress=bar)
    tell(DemoStep(1, f"simulated {len(configs)} cells into {logs}", summaries))

    bar = begin(2, f"ingest {logs} -> {lake_dir}")
    ingested = ingest([logs], lake_dir, options=IngestOptions(workers=cores), progress=bar)
    tell(DemoStep(2, "ingested", ingested))
    if ingested.nothing_read:
        msg = f"{logs}: no log of the demo could be ingested; the sources' errors are above"
        raise LogReadError(msg)

    lake = Lake(lake_dir)
    bar = begin(3, f"features of {lake_dir}")
    features = compute_features(lake, FeatureConfig(crop_size=plan.crop_size, workers=cores), progress=bar)
    tell(DemoStep(3, "features computed", features))

    begin(4, f"failure rate by class: pickeval sql --lake {lake_dir} '{CLASS_QUERY}'")
    by_class = connect_sql(lake_dir).sql(CLASS_QUERY).to_arrow_table()
    tell(DemoStep(4, "failure rate by class", by_class))

    begin(5, f"split {plan.split_name} by {plan.rule.strategy}")
    split = make_split(lake, name=plan.split_name, rule=plan.rule)
    tell(DemoStep(5, "split", split))

    trained: list[TrainedModel] = []
    for model in DEMO_MODELS:
        if missing := model.missing():
            trained.append(TrainedModel(model.name, None, missing))
            tell(DemoStep(6, f"skipped the {model.name} model", trained[-1]))
            continue
        folder = out / "models" / model.name
        bar = begin(6, f"train the {model.name} model into {folder}")
        if folder.exists():
            shutil.rmtree(folder)  # the demo owns its folder: a rerun trains the same model again
        model.train(lake, plan, folder, bar)
        trained.append(TrainedModel(model.name, folder))
        tell(DemoStep(6, f"trained the {model.name} model", trained[-1]))

    checkpoints: list[str | Path] = [m.checkpoint for m in trained if m.checkpoint is not None]
    begin(7, f"evaluate on the test picks of {plan.split_name}")
    run = evaluate_models(
        lake,
        [*checkpoints, "oracle"],
        baseline="picker",
        split=plan.split_name,
        options=EvaluationOptions(n_replicates=plan.replicates),
    )
    tell(DemoStep(7, "evaluated", run))

    begin(8, "report")
    report = build_report(
        lake, [*checkpoints, "oracle"], baseline="picker", split=plan.split_name, run_id=run.run_id
    )
    page, markdown = out / "report.html", out / "report.md"
    write_report(report, page)
    write_report(report, markdown, fmt="md")
    tell(DemoStep(8, "report written", report))

    names = [info.name for info in run.models if info.model_id != run.baseline.model_id]
    trained_names = [n for n in names if n != "oracle"]
    planned = next((n for n in trained_names if n == PLANNED_MODEL), "")
    return DemoResult(
        out=out,
        logs=logs,
        lake=lake_dir,
        plan=plan,
        cells=tuple(summaries),
        ingest=ingested,
        features=features,
        failure_by_class=by_class,
        split=split,
        models=tuple(trained),
        run=run,
        report=report,
        report_html=page,
        report_md=markdown,
        verdicts=verdicts_of(
            run, trained_names, planned=planned, level=LEVEL, planned_power=plan.power().power
        ),
        seconds=time.monotonic() - started,
    )
