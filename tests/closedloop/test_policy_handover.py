"""A model policy travels to a worker process without its loaded model, and a logged scene can be shown
to it afterwards (`scene_view`): what it would have chosen there."""

from __future__ import annotations

import pickle
from typing import TYPE_CHECKING

import numpy as np
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE
from pickeval.loop import ModelPolicy, load_policy
from pickeval.models.checkpoint import CheckpointMeta, write_checkpoint
from pickeval.sim.cell import PickCell, scene_view
from pickeval.sim.config import CellConfig

if TYPE_CHECKING:
    from pathlib import Path

CONFIG = CellConfig(cell_id="cell-h", seed=13)


def test_a_policy_pickles_without_its_model_and_chooses_alike() -> None:
    policy = load_policy("picker", rule="threshold", threshold=0.5)
    assert policy._scorer is not None
    copy = pickle.loads(pickle.dumps(policy))
    assert copy._scorer is None and (copy.name, copy.rule, copy.threshold) == (
        "model:picker",
        "threshold",
        0.5,
    )
    scene = next(PickCell(CONFIG, render_colour=False).run(1))
    view = scene_view(scene, CONFIG)
    rng = np.random.default_rng(0)
    assert copy.choose(view, rng) == policy.choose(view, rng)


def test_a_checkpoint_as_the_picker_is_refused_on_workers(tmp_path: Path) -> None:
    folder = tmp_path / "shallow"
    folder.mkdir()
    (folder / "model.json").write_bytes(b"{}")
    write_checkpoint(
        folder, CheckpointMeta("shallow", "shallow", "", 1, None, "default", (), {}), ["model.json"]
    )
    base = ["simulate", "--config", "item-cell.toml", "--scenes", "1", "--out", str(tmp_path / "logs")]
    refused = CliRunner().invoke(app, [*base, "--policy", f"model:{folder}", "--workers", "2"])
    assert refused.exit_code == EXIT_USAGE
    assert "--workers 2: a checkpoint as the picker runs its cells one after the other" in refused.output
    assert load_policy("oracle", workers=2).name == "model:oracle"  # the built-ins run on workers


def test_a_logged_scene_shows_the_policy_what_the_cell_showed() -> None:
    scenes = list(PickCell(CONFIG, render_colour=False).run(5))  # the standard policy
    picker = ModelPolicy("picker")
    for scene in scenes:
        choice = picker.choose(scene_view(scene, CONFIG), np.random.default_rng(0))
        assert choice is not None and scene.executed is not None
        assert choice.candidate == scene.executed and choice.propensity == 1.0
