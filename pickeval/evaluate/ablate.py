"""Ablation plans (``pickeval ablate``): variants of one deep config, everything else equal.

A plan is a TOML file::

    name = "ablations-cpu"
    split = "default"          # every variant trains on its train role and is tested on its test role
    config = "cpu-small"       # the base config: a shipped name or a path (relative to the plan)
    default = "default"        # the variant every other one is compared with (DeLong's paired test)
    init = ""                  # optional MultiMAE weights: variants with init = true start from them

    [shared]                   # overrides of the base config for every variant
    finetune.epochs = 3

    [[variants]]
    name = "default"
    axis = "reference"

    [[variants]]
    name = "mean pooling"
    axis = "token weighting"
    finetune.pooling = "mean"  # overrides of this variant, checked like a config file

Variants with the same encoder, pretraining settings, seed and split share one in-domain pretraining
(trained once, in ``<out>/pretrain-<digest>/``; one found there that saw the split's held-out scenes
is refused); ``finetune.init = "random"`` variants skip it. Every
variant's crops must be in the lake: the plan is refused before anything trains when one is not.
Finished variants are reused when the plan runs again (their checkpoints hold their configs), and a
killed variant resumes. The evaluation goes through the evaluation runner (its ``evaluations`` rows,
the default variant as baseline, the picker beside) and the table is written to ``<out>/ablations.md``.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pickeval.config import dumps_toml, read_toml
from pickeval.config.plain_text import markdown_text
from pickeval.errors import ConfigError
from pickeval.lake import Lake
from pickeval.models.checkpoint import METADATA_FILE, read_checkpoint
from pickeval.models.deep.config import DeepConfig, config_path, load_deep_config
from pickeval.models.deep.data import crop_files, selections
from pickeval.models.deep.train import check_pretraining, pretrain_deep, train_deep

if TYPE_CHECKING:
    from pickeval.engine import Progress
    from pickeval.evaluate.run import EvaluationRun

__all__ = ["AblationPlan", "AblationResult", "Variant", "load_plan", "run_plan"]

PLAN_KEYS = frozenset({"name", "split", "config", "default", "init", "shared", "variants"})
VARIANT_KEYS = frozenset({"name", "axis", "init"})


@dataclass(frozen=True)
class Variant:
    name: str
    axis: str
    config: DeepConfig
    use_init: bool = False

    @property
    def slug(self) -> str:
        return re.sub(r"[^a-z0-9]+", "-", self.name.lower()).strip("-") or "variant"


@dataclass(frozen=True)
class AblationPlan:
    name: str
    split: str
    default: str
    variants: tuple[Variant, ...]
    init: Path | None = None
    origin: str = ""


def _dotted(data: Mapping[str, Any], prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_dotted(value, name + "."))
        else:
            out[name] = value
    return out


def _text(data: Mapping[str, Any], key: str, where: str, default: str | None = None) -> str:
    value = data.get(key, default)
    if not isinstance(value, str) or (default is None and not value):
        msg = f"{where}: {key} must be a non-empty string"
        raise ConfigError(msg)
    return value


def load_plan(path: Path | str) -> AblationPlan:
    """Read and check a plan (a TOML file, or a shipped one by name: ``ablations-cpu.toml``); every
    variant's config is built, so a bad override fails here."""
    source = Path(path)
    shipped = Path(str(resources.files("pickeval.models.deep") / "configs" / source.name))
    if not source.is_file() and source.name == str(path) and shipped.is_file():
        source = shipped
    data = read_toml(source)
    where = str(source)
    unknown = sorted(set(data) - PLAN_KEYS)
    if unknown:
        msg = f"{where}: unknown key {unknown[0]!r}; a plan has {', '.join(sorted(PLAN_KEYS))}"
        raise ConfigError(msg)
    base_name = _text(data, "config", where)
    relative = source.parent / base_name
    base: Path | str = relative if relative.is_file() else config_path(base_name)
    shared = data.get("shared", {})
    if not isinstance(shared, Mapping):
        raise ConfigError(f"{where}: [shared] must be a table of config overrides")
    raw = data.get("variants")
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{where}: list the variants as [[variants]] tables")
    init_text = _text(data, "init", where, default="")
    init = (source.parent / init_text) if init_text else None
    variants: list[Variant] = []
    for k, entry in enumerate(raw):
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{where}: variants[{k}] must be a table")
        name = _text(entry, "name", f"{where}: variants[{k}]")
        overrides = _dotted({key: v for key, v in entry.items() if key not in VARIANT_KEYS})
        use_init = entry.get("init", False)
        if not isinstance(use_init, bool) or (use_init and init is None):
            msg = f"{where}: variant {name!r}: init must be true or false, and true needs the plan's init"
            raise ConfigError(msg)
        config = load_deep_config(
            base,
            overrides={**_dotted(shared), **overrides, "name": name},
            overrides_origin=f"{where}, variant {name!r}",
        )
        variants.append(Variant(name, str(entry.get("axis", "")), config, use_init))
    names = [v.name for v in variants]
    if len(set(names)) != len(names) or len({v.slug for v in variants}) != len(names):
        raise ConfigError(f"{where}: variant names must be distinct (also once lower-cased): {names}")
    default = _text(data, "default", where, default=names[0])
    if default not in names:
        raise ConfigError(f"{where}: default {default!r} is not a variant ({', '.join(names)})")
    split = _text(data, "split", where, default="default")
    return AblationPlan(
        _text(data, "name", where, default=source.stem), split, default, tuple(variants), init, where
    )


def _pretrain_key(config: DeepConfig, split: str) -> str:
    # The split too: a pretraining sees its train role's scenes, which another split may hold out.
    payload = json.dumps(
        [config.seed, dumps_toml(config.encoder), dumps_toml(config.pretrain), config.device, split],
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:12]


@dataclass(frozen=True)
class AblationResult:
    plan: AblationPlan
    run: EvaluationRun
    checkpoints: dict[str, Path]
    model_ids: dict[str, str]
    table_path: Path
    seconds: dict[str, float] = field(default_factory=dict)

    def rows(self) -> list[dict[str, Any]]:
        out = []
        base_id = self.model_ids[self.plan.default]
        for variant in self.plan.variants:
            mid = self.model_ids[variant.name]
            delong = self.run.metric(mid, "auc", method="delong")
            boot = self.run.metric(mid, "auc", method="scene_bootstrap")
            p = None if mid == base_id else self.run.metric(mid, "delong_p").value
            out.append(
                {
                    "variant": variant.name,
                    "axis": variant.axis,
                    "auc": delong.value,
                    "low": boot.low,
                    "high": boot.high,
                    "p": p,
                    "seconds": self.seconds.get(variant.name),
                }
            )
        return out

    def markdown(self) -> str:
        # Plan and variant names are text from the plan's file: escaped, never code spans or columns.
        head = (
            f"Ablations {markdown_text(self.plan.name)}: test AUC on {self.run.n} picks of split "
            f"{markdown_text(self.run.split)} ({self.run.n_failure} failures), 95 % scene-bootstrap "
            f"interval, DeLong p against {markdown_text(self.plan.default)}; evaluation run "
            f"{markdown_text(self.run.run_id)}.\n\n"
        )
        lines = [
            "| axis | variant | test AUC | 95 % interval | DeLong p | finetuning s |",
            "|---|---|---|---|---|---|",
        ]
        for r in self.rows():
            interval = f"{r['low']:.3f}-{r['high']:.3f}" if r["low"] is not None else "-"
            p = "(default)" if r["p"] is None else f"{r['p']:.3g}"
            secs = f"{r['seconds']:.0f}" if r["seconds"] is not None and r["seconds"] == r["seconds"] else "-"
            auc = f"{r['auc']:.3f}" if r["auc"] is not None else "-"
            axis, variant = markdown_text(str(r["axis"])), markdown_text(str(r["variant"]))
            lines.append(f"| {axis} | {variant} | {auc} | {interval} | {p} | {secs} |")
        picker = self.run.metric("picker", "auc", method="delong")
        lines.append(f"| reference | engineered picker | {picker.value:.3f} | - | - | - |")
        return head + "\n".join(lines) + "\n"


def _reusable(folder: Path, config: DeepConfig) -> bool:
    if not (folder / METADATA_FILE).is_file():
        return False
    return read_checkpoint(folder).config_toml == dumps_toml(config)


def run_plan(
    lake: Lake | Path | str,
    plan: AblationPlan,
    *,
    out: Path | str,
    n_replicates: int = 1000,
    progress: Progress | None = None,
) -> AblationResult:
    """Train (or reuse) every variant, evaluate them together and write the Markdown table."""
    from pickeval.evaluate.run import EvaluationOptions, evaluate_models

    store = lake if isinstance(lake, Lake) else Lake(lake)
    folder = Path(out)
    for variant in plan.variants:  # every variant's crops, before anything trains
        for selection, _ in selections(variant.config.finetune):
            crop_files(store, selection)
    folder.mkdir(parents=True, exist_ok=True)
    checkpoints: dict[str, Path] = {}
    for variant in plan.variants:
        target = folder / "variants" / variant.slug
        if _reusable(target, variant.config):
            checkpoints[variant.name] = target
            continue
        if target.exists():
            msg = f"{target}: a checkpoint of another config; delete it to retrain variant {variant.name!r}"
            raise ConfigError(msg)
        pretrained: Path | None = None
        init = plan.init if variant.use_init else None
        if variant.config.finetune.init == "pretrained" and init is None:
            pretrained = folder / f"pretrain-{_pretrain_key(variant.config, plan.split)}"
            if (pretrained / METADATA_FILE).is_file():
                fix = f"remove {pretrained} to pretrain again on split {plan.split!r}"
                check_pretraining(store, pretrained, split=plan.split, fix=fix)
            else:
                pretrain_deep(
                    store, split=plan.split, out=pretrained, config=variant.config, progress=progress
                )
        train_deep(
            store,
            split=plan.split,
            out=target,
            config=variant.config,
            stage="finetune",
            init=init,
            pretrained=pretrained,
            progress=progress,
        )
        checkpoints[variant.name] = target
    default = checkpoints[plan.default]
    others = [checkpoints[v.name] for v in plan.variants if v.name != plan.default]
    run = evaluate_models(
        store,
        [*others, "picker"],
        baseline=default,
        split=plan.split,
        role="test",
        options=EvaluationOptions(n_replicates=n_replicates),
    )
    metas = {name: read_checkpoint(path) for name, path in checkpoints.items()}
    model_ids = {name: meta.content_hash for name, meta in metas.items()}
    # The finetuning's own time, recorded in its checkpoint (so a reused variant keeps it).
    seconds = {name: float(meta.run.get("train_seconds", float("nan"))) for name, meta in metas.items()}
    table_path = folder / "ablations.md"
    result = AblationResult(plan, run, checkpoints, model_ids, table_path, seconds)
    table_path.write_text(result.markdown())
    return result
