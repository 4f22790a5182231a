"""A checkpoint as the cell's picker: it scores the candidates by the lake path's own features (the
executed candidate's features and score are what ``pickeval features`` and ``predict`` give its pick
after ingest), its log records the policy and propensity 1, and a threshold declines to pick."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE, ConfigError
from pickeval.features import FeatureConfig, compute_features
from pickeval.ingest import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.loop import ClosedLoopModelError, ModelPolicy, candidate_features, load_scorer
from pickeval.models import feature_matrix, read_predictions
from pickeval.models.checkpoint import CheckpointMeta, read_checkpoint, write_checkpoint
from pickeval.models.predict import predict
from pickeval.sim.cell import PickCell, first_attempt_id
from pickeval.sim.config import CellConfig
from pickeval.sim.logwriter import write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.sim.picker import Choice
    from pickeval.sim.policy import SceneView

CONFIG = CellConfig(cell_id="cell-m", seed=9)


@dataclass
class _Recording:
    """The model policy, remembering each scene's view and scores."""

    inner: ModelPolicy
    seen: list[tuple[SceneView, np.ndarray]] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.inner.name

    @property
    def reads_truth(self) -> bool:
        return self.inner.reads_truth

    def choose(self, view: SceneView, rng: np.random.Generator) -> Choice | None:
        self.seen.append((view, self.inner.scores(view)))
        return self.inner.choose(view, rng)


def _closed_loop_lake(tmp_path: Path, policy: _Recording, scenes: int) -> Lake:
    cell = PickCell(CONFIG, policy=policy)
    write_cell_log(cell.run(scenes), tmp_path / "logs", config=CONFIG)
    ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(workers=1))
    compute_features(tmp_path / "lake", FeatureConfig(compute_crops=False, workers=1))
    return Lake(tmp_path / "lake")


def test_the_executed_candidates_features_and_score_are_the_lake_paths(
    tmp_path: Path, shallow_checkpoint: Path
) -> None:
    policy = _Recording(ModelPolicy(shallow_checkpoint))
    lake = _closed_loop_lake(tmp_path, policy, scenes=6)
    picks = lake.table(
        "picks", columns=["pick_id", "candidate_index", "policy", "propensity", "propensity_source"]
    )
    rows = sorted(picks.to_pylist(), key=lambda r: r["pick_id"])
    assert len(rows) == 6
    assert {(r["policy"], r["propensity"], r["propensity_source"]) for r in rows} == {
        ("model:shallow", 1.0, "logged")
    }
    matrix = feature_matrix(lake)
    by_pick = dict(zip(matrix.pick_ids, matrix.values, strict=True))
    scene_picks = lake.table("picks", columns=["pick_id", "attempt_id", "candidate_index"]).to_pylist()
    attempt_of = {r["pick_id"]: (r["attempt_id"], r["candidate_index"]) for r in scene_picks}
    predict(lake, shallow_checkpoint)
    model_id = read_checkpoint(shallow_checkpoint).content_hash
    scores = {r["pick_id"]: r["score"] for r in read_predictions(lake, model_id).to_pylist()}
    for pick_id, (attempt, index) in attempt_of.items():
        view, loop_scores = policy.seen[attempt - first_attempt_id(CONFIG.seed)]  # one attempt a scene
        assert index == int(np.argmax(loop_scores))  # the argmax was executed
        loop_row = candidate_features(view, FeatureConfig()).values[index]
        lake_row = by_pick[pick_id]
        np.testing.assert_array_equal(loop_row, lake_row)  # NaN where the lake has NaN, equal elsewhere
        assert scores[pick_id] == pytest.approx(loop_scores[index], rel=1e-6)


def test_a_threshold_above_every_score_picks_nothing_and_leaves_the_tote() -> None:
    policy = ModelPolicy("picker", rule="threshold", threshold=5.0)  # the picker's scores stay below 1.5
    cell = PickCell(CONFIG, render_colour=False, policy=policy)
    scenes = list(cell.run(4))
    assert all(s.executed is None and s.outcome is None and s.candidates for s in scenes)
    assert len({s.items_in_tote for s in scenes}) == 1  # nothing left the tote
    assert {s.policy for s in scenes} == {"model:picker"}


def test_a_threshold_picks_exactly_where_the_best_score_reaches_it() -> None:
    scores = [max(c.score for c in s.candidates) for s in PickCell(CONFIG, render_colour=False).run(1)]
    threshold = float(np.float32(scores[0]))  # the first scene's best reaches it exactly
    scenes = list(
        PickCell(
            CONFIG, render_colour=False, policy=ModelPolicy("picker", rule="threshold", threshold=threshold)
        ).run(6)
    )
    for scene in scenes:
        best = max(float(np.float32(c.score)) for c in scene.candidates)
        assert (scene.executed is not None) == (best >= threshold)
    assert scenes[0].executed is not None


def test_closed_loop_refusals_are_one_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"--rule threshold needs --threshold T"):
        ModelPolicy("picker", rule="threshold")
    with pytest.raises(ConfigError, match=r"--threshold is read by --rule threshold only"):
        ModelPolicy("picker", threshold=0.5)
    with pytest.raises(ConfigError, match=r"--rule 'best': choose one of argmax, threshold"):
        ModelPolicy("picker", rule="best")
    with pytest.raises(ClosedLoopModelError, match=r"neither a built-in model"):
        ModelPolicy(tmp_path / "absent")
    deep = tmp_path / "deep"
    deep.mkdir()
    (deep / "weights.safetensors").write_bytes(b"0")
    meta = CheckpointMeta("deep", "deep", "", None, 1, "default", (), {})
    write_checkpoint(deep, meta, ["weights.safetensors"])
    with pytest.raises(ClosedLoopModelError, match=r"a deep checkpoint cannot pick in the cell yet") as err:
        load_scorer(deep)
    assert "\n" not in str(err.value)
    fused = tmp_path / "fused"  # the deep network with expert features: crops too
    fused.mkdir()
    (fused / "weights.safetensors").write_bytes(b"0")
    write_checkpoint(
        fused, CheckpointMeta("fused", "fused", "", None, 1, "default", (), {}), ["weights.safetensors"]
    )
    with pytest.raises(ClosedLoopModelError, match=r"a fused checkpoint cannot pick in the cell yet"):
        load_scorer(fused)


def test_simulate_runs_a_checkpoint_as_the_picker(tmp_path: Path, shallow_checkpoint: Path) -> None:
    base = [
        "simulate",
        "--config",
        "item-cell.toml",
        "--scenes",
        "3",
        "--seed",
        "2",
        "--out",
        str(tmp_path / "logs"),
    ]
    done = CliRunner().invoke(app, [*base, "--policy", f"model:{shallow_checkpoint}"])
    assert done.exit_code == 0, done.output
    ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(workers=1))
    picks = Lake(tmp_path / "lake").table("picks", columns=["policy", "propensity"])
    assert picks.to_pylist() == [{"policy": "model:shallow", "propensity": 1.0}] * 3
    for extra, said in (
        (["--epsilon", "0.1"], "--epsilon is read by a policy of the cell"),
        (["--rule", "threshold"], "--rule threshold needs --threshold T"),
    ):
        refused = CliRunner().invoke(
            app, [*base[:-1], str(tmp_path / "x"), "--policy", "model:picker", *extra]
        )
        assert refused.exit_code == EXIT_USAGE and said in refused.output, refused.output
    refused = CliRunner().invoke(app, [*base[:-1], str(tmp_path / "y"), "--threshold", "0.5"])
    assert (
        refused.exit_code == EXIT_USAGE
        and "--threshold is read with --policy model:CKPT only" in refused.output
    )
    refused = CliRunner().invoke(app, [*base[:-1], str(tmp_path / "z"), "--policy", "model:"])
    assert refused.exit_code == EXIT_USAGE and "names no model" in refused.output
