"""A model policy travels to a worker process without its loaded model (a checkpoint's to a spawned one,
where it loads it), and a logged scene can be shown to it afterwards (`scene_view`): what it would have
chosen there."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from typing import TYPE_CHECKING

import numpy as np

from pickeval.loop import ModelPolicy, load_policy
from pickeval.sim.cell import PickCell, scene_view
from pickeval.sim.config import CellConfig
from tests.support.kill_at import REPO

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


def test_a_checkpoint_picks_on_two_workers_as_on_one(tmp_path: Path, shallow_checkpoint: Path) -> None:
    """The command loads the checkpoint to check it before any cell runs, which starts XGBoost's
    OpenMP threads; forked workers then waited forever in their own load of it. Run as a command with
    a deadline, so that a stall fails instead of hanging the suite."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    trees = []
    for workers in (1, 2):
        out = tmp_path / f"workers-{workers}"
        command = [sys.executable, "-m", "pickeval.cli", "simulate", "--config", "item-cell.toml"]
        command += ["--cells", "2", "--scenes", "3", "--seed", "4", "--out", str(out)]
        command += ["--policy", f"model:{shallow_checkpoint}", "--workers", str(workers)]
        done = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=REPO, env=env)
        assert done.returncode == 0, done.stderr
        trees.append({p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()})
    one, two = trees
    assert len([p for p in one if p.suffix == ".mcap"]) == 2  # one log a cell
    assert one == two
    assert load_policy("oracle").forks_safely and not load_policy(shallow_checkpoint).forks_safely


def test_a_logged_scene_shows_the_policy_what_the_cell_showed() -> None:
    scenes = list(PickCell(CONFIG, render_colour=False).run(5))  # the standard policy
    picker = ModelPolicy("picker")
    for scene in scenes:
        choice = picker.choose(scene_view(scene, CONFIG), np.random.default_rng(0))
        assert choice is not None and scene.executed is not None
        assert choice.candidate == scene.executed and choice.propensity == 1.0
