"""Commands of the deep model: ``train deep`` and ``ablate``. torch is imported only when one runs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pickeval.cli._app import app, command, train_app
from pickeval.cli.progress_lines import echo_line
from pickeval.errors import ConfigError


def _need_torch() -> None:
    try:
        import safetensors  # noqa: F401
        import torch  # noqa: F401
    except ImportError as err:
        msg = f"the deep model needs torch and safetensors: pip install 'pickeval[deep]' ({err})"
        raise ConfigError(msg) from err


@train_app.command("deep")
@command
def train_deep_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder (with features and crops).")],
    split: Annotated[str, typer.Option("--split", help="The split to train on (`pickeval split`).")],
    out: Annotated[Path, typer.Option("--out", help="New folder for the checkpoint.")],
    config: Annotated[
        str,
        typer.Option(
            "--config", help="tiny, cpu-small, base, or a TOML file (fields at top level or in a deep table)."
        ),
    ] = "cpu-small",
    stage: Annotated[
        str, typer.Option("--stage", help="pretrain, finetune, or auto (pretrain first when needed).")
    ] = "auto",
    init: Annotated[
        Path | None, typer.Option("--init", help="MultiMAE weights (.safetensors or a torch state dict).")
    ] = None,
    pretrained: Annotated[
        Path | None, typer.Option("--pretrained", help="A `--stage pretrain` checkpoint to finetune.")
    ] = None,
) -> None:
    """Train the deep model: in-domain MultiMAE pretraining and/or the pick-success finetuning.

    A killed run continues where it stopped when started again with the same arguments."""
    if stage not in ("auto", "pretrain", "finetune"):
        raise ConfigError(f"--stage {stage!r}: give pretrain, finetune or auto")
    _need_torch()
    from rich.console import Console

    from pickeval.cli.console import RichProgress
    from pickeval.models.deep.config import load_deep_config
    from pickeval.models.deep.model import DeepModel
    from pickeval.models.deep.train import train_deep

    settings = load_deep_config(config)
    with RichProgress(Console(stderr=True), transient=True) as progress:
        result = train_deep(
            lake,
            split=split,
            out=out,
            config=settings,
            stage=stage,  # type: ignore[arg-type]
            init=init,
            pretrained=pretrained,
            progress=progress,
        )
    if isinstance(result, DeepModel):
        meta = result.meta
        echo_line(f"{out}: model {meta.name} {meta.content_hash[:12]}, encoder from {meta.extra['init']}")
        typer.echo(
            f"validation: AUC {meta.validation['auc']:.3f}, log loss {meta.validation['log_loss']:.3f} "
            f"on {int(meta.validation['n'])} picks (best epoch {meta.extra['best_epoch'] + 1}, "
            f"{meta.extra['steps']} steps on {meta.run.get('device', '?')})"
        )
    else:
        typer.echo(
            f"{out}: pretraining {result.name} {result.content_hash[:12]}, {result.extra['steps']} steps"
        )
        typer.echo(f"final loss {result.validation.get('loss', float('nan')):.4f}")


@app.command("ablate")
@command
def ablate_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder (with features and crops).")],
    plan: Annotated[Path, typer.Option("--plan", help="The plan: a TOML of variants (ablations-cpu.toml).")],
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Folder for the checkpoints and the table (default: beside the plan)."),
    ] = None,
    replicates: Annotated[
        int, typer.Option("--replicates", min=2, help="Scene-bootstrap replicates (at least 2).")
    ] = 1000,
) -> None:
    """Train every variant of a plan on the same split, evaluate them on its test picks, and write the
    table: test AUC with its scene-bootstrap interval and DeLong's p against the default variant."""
    _need_torch()
    from rich.console import Console

    from pickeval.cli.console import RichProgress
    from pickeval.evaluate.ablate import load_plan, run_plan

    loaded = load_plan(plan)
    folder = out or plan.with_suffix("")
    with RichProgress(Console(stderr=True), transient=True) as progress:
        result = run_plan(lake, loaded, out=folder, n_replicates=replicates, progress=progress)
    typer.echo(result.markdown())
    typer.echo(f"table written to {result.table_path}; evaluation run {result.run.run_id}")
