"""Commands of the model layers: split, train, predict, evaluate."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pickeval.cli._app import app, command, train_app
from pickeval.cli.progress_lines import echo_line

# --- models -----------------------------------------------------------------------------------------
# (commands `split`, `train shallow`, `predict`, `evaluate`)


@app.command("split")
@command
def split_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    name: Annotated[str, typer.Option("--name", help="Split name (an existing one grows).")] = "default",
    strategy: Annotated[
        str, typer.Option("--strategy", help="scene (default), block, tote, time or cell.")
    ] = "scene",
    shares: Annotated[
        str, typer.Option("--shares", help="train,validation,test shares (scene, block and tote).")
    ] = "0.7,0.15,0.15",
    salt: Annotated[str | None, typer.Option("--salt", help="Hash salt (a new salt, a new split).")] = None,
    block_minutes: Annotated[
        float | None, typer.Option("--block-minutes", help="Length of a block of consecutive scenes.")
    ] = None,
    test_from: Annotated[
        str | None, typer.Option("--test-from", help="time: ISO date or time where the test period starts.")
    ] = None,
    validation_from: Annotated[
        str | None, typer.Option("--validation-from", help="time: where the validation period starts.")
    ] = None,
    test_cells: Annotated[
        list[str] | None, typer.Option("--test-cells", help="cell: the cells held out for test.")
    ] = None,
    validation_cells: Annotated[
        list[str] | None, typer.Option("--validation-cells", help="cell: the cells held out for validation.")
    ] = None,
) -> None:
    """Assign every pick a role (train / validation / test), stored as the lake's `splits` table.

    Deterministic and append-only: re-running adds new picks by the same rule and moves none. A split
    by time, by tote (`--strategy tote`, the totes the logs name) or by blocks of consecutive scenes is
    the honest one for a claim that a model generalises."""
    from pickeval.config import load_config
    from pickeval.errors import ConfigError
    from pickeval.splits import SplitRule, make_split

    try:
        train, validation, test = (float(x) for x in shares.split(","))
    except ValueError as err:
        raise ConfigError(f"--shares {shares!r}: give three numbers, e.g. 0.7,0.15,0.15") from err
    options: dict[str, object | None] = {
        "strategy": strategy,
        "train": train,
        "validation": validation,
        "test": test,
        "salt": salt,
        "block_minutes": block_minutes,
        "test_from": test_from,
        "validation_from": validation_from,
        "test_cells": tuple(test_cells) if test_cells else None,
        "validation_cells": tuple(validation_cells) if validation_cells else None,
    }
    overrides = {k: v for k, v in options.items() if v is not None}
    rule = load_config(SplitRule, SplitRule(), overrides=overrides, overrides_origin="command line")
    for line in make_split(lake, name=name, rule=rule).lines():
        typer.echo(line)


@train_app.command("shallow")
@command
def train_shallow_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder (with features).")],
    split: Annotated[str, typer.Option("--split", help="The split to train on (`pickeval split`).")],
    out: Annotated[Path, typer.Option("--out", help="New folder for the checkpoint.")],
    config: Annotated[
        Path | None, typer.Option("--config", help="TOML of hyper-parameters (top level or [shallow]).")
    ] = None,
) -> None:
    """Train the shallow model (XGBoost on the expert features), early-stopped on validation AUC."""
    from pickeval.cli.console import RichProgress
    from pickeval.models import load_shallow_config, train_shallow

    with RichProgress(transient=True) as progress:
        model = train_shallow(
            lake, split=split, out=out, config=load_shallow_config(config), progress=progress
        )
    meta = model.meta
    best = meta.extra["best_iteration"]
    echo_line(f"{out}: model {meta.name} {meta.content_hash[:12]}, best round {best}")
    typer.echo(
        f"validation: AUC {meta.validation['auc']:.3f}, log loss {meta.validation['log_loss']:.3f} "
        f"on {int(meta.validation['n'])} picks"
    )


@app.command("predict")
@command
def predict_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    model: Annotated[str, typer.Option("--model", help="Checkpoint folder, or picker / oracle.")],
    split: Annotated[str | None, typer.Option("--split", help="Score only the picks of this split.")] = None,
    role: Annotated[str | None, typer.Option("--role", help="Of the split, only this role.")] = None,
    candidates: Annotated[
        bool,
        typer.Option(
            "--candidates",
            help="Score every logged candidate of each scene (of the split's scenes) into the "
            "candidate_predictions table instead: picker (its logged score), shallow (needs `pickeval "
            "features --candidates`), oracle (needs the cell's candidate_truth); deep is refused.",
        ),
    ] = False,
) -> None:
    """Write the model's scores of the lake's picks to the `predictions` table (new picks only)."""
    if candidates:
        from pickeval.models.predict_candidates import predict_candidates

        lines = predict_candidates(lake, model, split=split, role=role).lines()
    else:
        from pickeval.models import predict

        lines = predict(lake, model, split=split, role=role).lines()
    for line in lines:
        echo_line(line)


@app.command("evaluate")
@command
def evaluate_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    models: Annotated[
        list[str],
        typer.Option(
            "--models", help="A checkpoint folder, picker or oracle; once per model: --models A --models B."
        ),
    ],
    baseline: Annotated[str, typer.Option("--baseline", help="The model compared against.")] = "picker",
    split: Annotated[
        str | None, typer.Option("--split", help="Default: the split the checkpoints were trained on.")
    ] = None,
    role: Annotated[str, typer.Option("--role", help="train, validation or test.")] = "test",
    acceptance: Annotated[
        float | None, typer.Option("--acceptance", help="The baseline's operating acceptance (default 0.8).")
    ] = None,
    baseline_threshold: Annotated[
        float | None, typer.Option("--baseline-threshold", help="Or the score the cell runs the baseline at.")
    ] = None,
    slices: Annotated[
        list[str] | None, typer.Option("--slice", help="Extra slice: a column of the pick_features view.")
    ] = None,
    replicates: Annotated[
        int, typer.Option("--replicates", min=2, help="Bootstrap replicates (at least 2).")
    ] = 1000,
    seed: Annotated[
        int,
        typer.Option(
            "--seed", help="Bootstrap seed (stored with the run; each model's draws derive from it)."
        ),
    ] = 0,
    allow_overlap: Annotated[
        bool,
        typer.Option(
            "--allow-overlap",
            help="Evaluate even a model that saw some evaluated picks in training (flagged on every page).",
        ),
    ] = False,
    as_of: Annotated[
        int | None,
        typer.Option(
            "--as-of",
            min=0,
            help="Read the lake as of this version (`pickeval lake history`); the run's rows are stored "
            "in the latest lake with lake_version VERSION.",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output on stdout.")] = False,
) -> None:
    """Every metric of every model on the same picks, stored in the `evaluations` table.

    Every input is read at one lake version, stored with the rows (`lake_version`, in the summary and
    in a report's header); --as-of VERSION reads that version again, so the same models give the
    same numbers after new logs arrived. The rows always go to the latest lake (an old version is
    never written to); predictions scored then are stored only while the picks table is unchanged.

    A model evaluated on picks it was fitted or early-stopped on is refused (exit 2) unless
    --allow-overlap; then the summary's first line, the JSON (`overlap`) and the stored run say so."""
    import json

    from pickeval.cli.console import RichProgress
    from pickeval.config import load_config
    from pickeval.evaluate.run import EvaluationOptions, evaluate_models
    from pickeval.lake import Lake

    defaults = EvaluationOptions()
    overrides: dict[str, object] = {"n_replicates": replicates, "seed": seed}
    if acceptance is not None:
        overrides["acceptance"] = acceptance
    if baseline_threshold is not None:
        overrides["baseline_threshold"] = baseline_threshold
    if slices:
        overrides["slices"] = (*defaults.slices, *slices)
    options = load_config(EvaluationOptions, defaults, overrides=overrides, overrides_origin="command line")
    with RichProgress(transient=True) as progress:
        run = evaluate_models(
            lake if as_of is None else Lake.open(lake, origin="--lake", as_of=as_of),
            models,
            baseline=baseline,
            split=split,
            role=role,
            options=options,
            allow_overlap=allow_overlap,
            progress=progress,
        )
    if as_json:
        typer.echo(json.dumps(run.to_json(), indent=2, allow_nan=False, default=str))
        return
    for line in run.summary_lines():
        echo_line(line)  # model names on one line each
