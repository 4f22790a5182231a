"""Commands of the deep models: ``train deep``, ``train fused`` and ``ablate``. torch is imported only
when one runs."""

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


_LAKE_HELP = "The lake folder (with features and crops)."
_CONFIG_HELP = (
    "tiny, cpu-small, base, fused-cpu-small, or a TOML file (fields at top level or in a deep table)."
)
_STAGE_HELP = "pretrain, finetune, or auto (pretrain first when needed)."
_INIT_HELP = "MultiMAE weights (.safetensors or a torch state dict)."
_PRETRAINED_HELP = "A `--stage pretrain` checkpoint to finetune."


def _train_command(kind: str, default_config: str, doc: str) -> None:
    """Register ``pickeval train KIND``: the deep and the fused model take the same options."""

    def train_command(
        lake: Annotated[Path, typer.Option("--lake", help=_LAKE_HELP)],
        split: Annotated[str, typer.Option("--split", help="The split to train on (`pickeval split`).")],
        out: Annotated[Path, typer.Option("--out", help="New folder for the checkpoint.")],
        config: Annotated[str, typer.Option("--config", help=_CONFIG_HELP)] = default_config,
        stage: Annotated[str, typer.Option("--stage", help=_STAGE_HELP)] = "auto",
        init: Annotated[Path | None, typer.Option("--init", help=_INIT_HELP)] = None,
        pretrained: Annotated[Path | None, typer.Option("--pretrained", help=_PRETRAINED_HELP)] = None,
    ) -> None:
        _train(kind, lake, split, out, config, stage, init, pretrained)

    train_command.__doc__ = doc
    train_command.__name__ = f"train_{kind}_command"
    train_app.command(kind)(command(train_command))


_RESUMES = "A killed run continues where it stopped when started again with the same arguments."
_train_command(
    "deep",
    "cpu-small",
    f"Train the deep model: in-domain MultiMAE pretraining and/or the pick-success finetuning.\n\n{_RESUMES}",
)
_train_command(
    "fused",
    "fused-cpu-small",
    "Train the fused model: the deep network with the shallow model's expert features in its head "
    f"(any deep config, made fused; its fused.features say which).\n\n{_RESUMES}",
)


def _train(
    kind: str,
    lake: Path,
    split: str,
    out: Path,
    config: str,
    stage: str,
    init: Path | None,
    pretrained: Path | None,
) -> None:
    if stage not in ("auto", "pretrain", "finetune"):
        raise ConfigError(f"--stage {stage!r}: give pretrain, finetune or auto")
    _need_torch()
    from rich.console import Console

    from pickeval.cli.console import RichProgress
    from pickeval.models.deep.config import load_deep_config
    from pickeval.models.deep.model import DeepModel
    from pickeval.models.deep.train import train_deep, train_fused

    settings = load_deep_config(config)
    if kind == "deep" and settings.kind == "fused":
        msg = f"--config {config}: a fused model's config (kind = 'fused'); train it with `train fused`"
        raise ConfigError(msg)
    with RichProgress(Console(stderr=True), transient=True) as progress:
        result = (train_fused if kind == "fused" else train_deep)(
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
