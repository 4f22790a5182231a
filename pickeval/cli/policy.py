"""Commands of off-policy evaluation: `exploration-size` (and `policy-eval`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from pickeval.cli._app import app, command


def _count(value: float) -> str:
    return (
        "never (the reference's own noise hides the change)" if math.isinf(value) else f"{math.ceil(value):,}"
    )


@app.command("exploration-size")
@command
def exploration_size_command(
    rate: Annotated[
        float, typer.Option("--rate", help="The reference rate (e.g. the picker's mispick rate).")
    ],
    change: Annotated[
        float, typer.Option("--change", help="The change to see: target minus reference (a rate difference).")
    ],
    relative: Annotated[
        bool, typer.Option("--relative", help="Read --change as a share of --rate (-0.38: 38 % fewer).")
    ] = False,
    ess_per_scene: Annotated[
        float | None,
        typer.Option("--ess-per-scene", help="A log's effective sample size over its scenes (policy-eval)."),
    ] = None,
    epsilon: Annotated[
        float | None,
        typer.Option("--epsilon", help="Epsilon-greedy exploration around the picker (1: uniform)."),
    ] = None,
    candidates: Annotated[
        float, typer.Option("--candidates", help="Candidates per scene (--epsilon).")
    ] = 20.0,
    agreement: Annotated[
        float, typer.Option("--agreement", help="Share of scenes where the target picks the picker's choice.")
    ] = 0.0,
    alpha: Annotated[float, typer.Option("--alpha", help="Significance level of the test.")] = 0.05,
    power: Annotated[float, typer.Option("--power", help="The power wanted.")] = 0.8,
    one_sided: Annotated[bool, typer.Option("--one-sided", help="A one-sided test.")] = False,
    estimator: Annotated[str, typer.Option("--estimator", help="snips (default) or ips.")] = "snips",
    reference_picks: Annotated[
        float | None,
        typer.Option("--reference-picks", help="Picks the reference rate was measured on (default: known)."),
    ] = None,
) -> None:
    """How many logged scenes (and exploration picks) it takes to see a change of a rate.

    One logged scene is worth --ess-per-scene scenes of the target (the effective sample size
    `policy-eval` reports over the scenes it read), or, for a deterministic target under epsilon-greedy
    logging, 1 / (a / (1 - e + e / K) + (1 - a) K / e) with a = --agreement and K = --candidates. The
    test is the report's: the estimate's interval excludes the reference rate."""
    from pickeval.errors import ConfigError
    from pickeval.metrics import exploration_size
    from pickeval.metrics.errors import MetricError
    from pickeval.metrics.exploration import SIZE_ESTIMATORS, epsilon_greedy_ess_per_scene

    if (ess_per_scene is None) == (epsilon is None):
        msg = "--ess-per-scene or --epsilon: give exactly one (what a logged scene is worth for the target)"
        raise ConfigError(msg)
    chosen = next((e for e in SIZE_ESTIMATORS if e == estimator), None)
    if chosen is None:
        msg = f"--estimator {estimator!r}: choose one of {', '.join(SIZE_ESTIMATORS)}"
        raise ConfigError(msg)
    absolute = change * rate if relative else change
    try:
        if epsilon is not None:
            ratio = epsilon_greedy_ess_per_scene(epsilon, candidates=candidates, agreement=agreement)
            share, source = (
                epsilon,
                f"epsilon {epsilon:g}, {candidates:g} candidates, agreement {agreement:g}",
            )
        else:
            ratio, share, source = float(ess_per_scene or 0.0), 1.0, "as given"
        size = exploration_size(
            rate,
            absolute,
            ess_per_scene=ratio,
            sig_level=alpha,
            power=power,
            alternative="one_sided" if one_sided else "two_sided",
            estimator=chosen,
            exploring_share=share,
            reference_picks=math.inf if reference_picks is None else reference_picks,
        )
    except MetricError as err:  # every value here is an option: the user's to fix
        raise ConfigError(f"exploration-size: {err}") from err
    sided = "one-sided" if one_sided else "two-sided"
    typer.echo(
        f"rate {size.reference_rate:.4g} -> {size.target_rate:.4g} (change {size.change:+.4g}), "
        f"{sided} alpha {size.sig_level:g}, power {size.power:g}, {size.estimator.upper()} interval"
    )
    typer.echo(f"one logged scene is worth {size.ess_per_scene:.4g} scenes of the target ({source})")
    typer.echo(f"effective sample size needed: {_count(size.effective_sample_size)}")
    typer.echo(f"logged scenes needed: {_count(size.scenes)}")
    if epsilon is not None:
        typer.echo(f"exploration picks among them (epsilon {epsilon:g}): {_count(size.exploration_picks)}")


@app.command("policy-eval")
@command
def policy_eval_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder (an exploration log).")],
    models: Annotated[
        list[str] | None,
        typer.Option(
            "--models", help="A checkpoint folder or oracle; once per model (the picker is always in)."
        ),
    ] = None,
    rule: Annotated[
        str, typer.Option("--rule", help="argmax (its top-scored candidate) or threshold (none below it).")
    ] = "argmax",
    threshold: Annotated[
        float | None,
        typer.Option("--threshold", help="--rule threshold: the score below which it picks nothing."),
    ] = None,
    reward_model: Annotated[
        str | None,
        typer.Option("--reward-model", help="The model DM and DR use (default: each target's own scores)."),
    ] = None,
    split: Annotated[
        str | None, typer.Option("--split", help="Default: the split the models were trained on (else all).")
    ] = None,
    role: Annotated[str, typer.Option("--role", help="The split's role whose scenes are read.")] = "test",
    allow_overlap: Annotated[
        bool, typer.Option("--allow-overlap", help="Estimate a model on scenes it learned from (flagged).")
    ] = False,
    estimators: Annotated[
        str, typer.Option("--estimators", help="Comma-separated: ips,snips,dm,dr,switch_dr,dr_shrinkage.")
    ] = "ips,snips,dm,dr,switch_dr,dr_shrinkage",
    show: Annotated[
        str, typer.Option("--show", help="The estimators printed (all are stored).")
    ] = "snips,dr",
    replicates: Annotated[int, typer.Option("--replicates", min=2, help="Tote-bootstrap replicates.")] = 1000,
    seed: Annotated[int, typer.Option("--seed", help="Bootstrap seed (stored with the run).")] = 0,
    confidence: Annotated[float, typer.Option("--confidence", help="Interval confidence.")] = 0.95,
    min_matches: Annotated[
        int, typer.Option("--min-matches", help="Fewer matching scenes: too few to tell.")
    ] = 10,
    min_ess: Annotated[
        float,
        typer.Option(
            "--min-ess", min=0, help="Fewer scenes' worth of evidence in the importance weights: too few."
        ),
    ] = 30.0,
    min_events: Annotated[
        int,
        typer.Option("--min-events", help="Fewer matching scenes with (or without) the outcome: too few."),
    ] = 5,
    max_width: Annotated[
        float,
        typer.Option(
            "--max-width", help="A wider interval is too few to tell (so is one wider than the logged rate)."
        ),
    ] = 0.2,
    store: Annotated[
        bool, typer.Option("--store/--no-store", help="Store the rows in policy_evaluations.")
    ] = True,
    as_of: Annotated[
        int | None,
        typer.Option(
            "--as-of",
            min=0,
            help="Read the lake as of this version (`pickeval lake history`); the rows are stored in the "
            "latest lake with lake_version VERSION.",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output on stdout.")] = False,
) -> None:
    """Each model as the cell's picker, estimated from the exploration log: success and every failure
    code's rate by IPS, SNIPS, DM, DR, switch-DR and DR-shrinkage with tote-bootstrap intervals, beside
    the logging policy's observed rates and the engineered picker, stored in `policy_evaluations`.

    The models' candidate scores come from `pickeval predict --candidates`; the scenes are the test
    role of the split the models were trained on (--split, --role), and a model that learned from one
    of them is refused (exit 2) unless --allow-overlap. A deterministic log (every propensity 1) is
    refused. Every input is read at one lake version, stored with the rows (`lake_version`); --as-of
    reads that version again. Under --rule threshold the rates are those of the picks the target makes,
    on the scenes it picks in; what a skipped scene leads to has no logged support and is not estimated."""
    import json

    from pickeval.config import load_config
    from pickeval.evaluate.policy_eval import PolicyEvalOptions, evaluate_policies
    from pickeval.lake import Lake

    overrides: dict[str, object] = {
        "rule": rule,
        "estimators": tuple(e.strip() for e in estimators.split(",") if e.strip()),
        "n_replicates": replicates,
        "seed": seed,
        "confidence": confidence,
        "min_matches": min_matches,
        "min_effective_sample_size": min_ess,
        "min_events": min_events,
        "max_interval_width": max_width,
    }
    if threshold is not None:
        overrides["threshold"] = threshold
    options = load_config(
        PolicyEvalOptions, PolicyEvalOptions(), overrides=overrides, overrides_origin="command line"
    )
    run = evaluate_policies(
        lake if as_of is None else Lake.open(lake, origin="--lake", as_of=as_of),
        models or [],
        options=options,
        reward_model=reward_model,
        split=split,
        role=role,
        allow_overlap=allow_overlap,
        store=store,
    )
    if as_json:
        typer.echo(json.dumps(run.to_json(), indent=2, allow_nan=False, default=str))
        return
    for line in run.lines(estimators=tuple(e.strip() for e in show.split(",") if e.strip())):
        typer.echo(line)
    typer.echo(
        "other changes and powers: pickeval exploration-size --ess-per-scene (a target's ESS per scene) "
        "--rate R --change C"
    )
