"""A hand-built exploration log: scenes, their candidates, one logged pick each with its propensity.

Each candidate has a true probability of every outcome; the cell logs the engineered score of each
candidate and explores epsilon-greedily around it (epsilon 1: uniform, 0: standard). Written with the
lake's own writers (`write_atomic`, one lake transaction) as the ingest would, and candidate predictions of
any scorer through the models layer's writer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

from pickeval.lake import Lake
from pickeval.lake.layout import Partition, part_name
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.parquet import table_layout, write_atomic
from pickeval.lake.transaction import transaction
from pickeval.models.candidate_store import write_candidate_scores
from pickeval.models.contract import ModelInfo
from pickeval.models.training_picks import TrainingPicks
from pickeval.schemas.lake import file_schema, pick_key, scene_key
from pickeval.schemas.outcomes import Outcome

if TYPE_CHECKING:
    from pathlib import Path

    from numpy.typing import NDArray

CELL = "bandit-cell"
START_NS = 1_772_409_600 * 1_000_000_000  # 2026-03-02T00:00Z
CODES = [o.code_name for o in Outcome]


@dataclass(frozen=True)
class BanditLog:
    """What was written, with the truth of every candidate (flat, scene by scene)."""

    root: Path
    scene_ids: list[str]
    offsets: NDArray[np.int64]
    p_outcome: NDArray[np.float64]  # (candidates, outcomes) in `Outcome` order
    picker_score: NDArray[np.float64]
    logged: NDArray[np.int64]  # position within the scene
    propensity: NDArray[np.float64]
    outcome: NDArray[np.int64]  # per scene, an `Outcome` value

    @property
    def p_success(self) -> NDArray[np.float64]:
        return self.p_outcome[:, Outcome.SUCCESS]


@dataclass(frozen=True)
class Scorer:
    """A stand-in model: its info, for scores written into ``candidate_predictions``, and the picks it
    learned from (none, as the built-ins: unless a test says otherwise)."""

    info: ModelInfo
    training_picks: TrainingPicks = field(default_factory=TrainingPicks)


def write_bandit_lake(
    root: Path,
    *,
    scenes: int = 400,
    epsilon: float = 0.5,
    seed: int = 0,
    totes_of: int = 5,
    policy: str = "",
    truth: bool = False,
    unlogged: int = 0,
    repeated: int = 0,
) -> BanditLog:
    """Write the log; ``truth``: the cell's ``candidate_truth`` too (every candidate's outcome
    probabilities), as a synthetic cell logs it; ``unlogged``: the first scenes' picks carry no
    propensity (an older recorder); ``repeated``: the last scenes get a second pick."""
    rng = np.random.default_rng(seed)
    sizes = rng.integers(3, 9, scenes)
    offsets = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
    n = int(offsets[-1])
    # Success near 0.75; failures split over the codes, mispick and multipick the likelier ones.
    p_success = 1.0 / (1.0 + np.exp(-(1.1 + rng.normal(0.0, 1.0, n))))
    split = rng.dirichlet([2.0, 1.0, 0.5, 2.0, 2.0, 0.3], n)
    p_outcome = np.column_stack([p_success, (1.0 - p_success)[:, None] * split])
    picker_score = p_success + rng.normal(0.0, 0.15, n)
    logged = np.empty(scenes, np.int64)
    propensity = np.empty(scenes)
    outcome = np.empty(scenes, np.int64)
    for s in range(scenes):
        lo, hi = offsets[s], offsets[s + 1]
        k = hi - lo
        prob = np.full(k, epsilon / k)
        prob[int(np.argmax(picker_score[lo:hi]))] += 1.0 - epsilon
        logged[s] = rng.choice(k, p=prob)
        propensity[s] = prob[logged[s]]
        outcome[s] = rng.choice(len(CODES), p=p_outcome[lo + logged[s]])
    name = policy or ("uniform" if epsilon == 1.0 else "standard" if epsilon == 0.0 else "epsilon-greedy")
    source = "b0"
    scene_rows, cand_rows, pick_rows = [], [], []
    truth_rows: list[dict[str, object]] = []
    scene_ids = []
    for s in range(scenes):
        stamp_ns = START_NS + s * 10_000_000_000
        stamp = datetime.fromtimestamp(stamp_ns / 1e9, tz=UTC)
        sid = scene_key(CELL, stamp_ns)
        scene_ids.append(sid)
        scene_rows.append({"scene_id": sid, "stamp": stamp, "stamp_ns": stamp_ns, "source_id": source})
        for c in range(offsets[s + 1] - offsets[s]):
            cand_rows.append(
                {"scene_id": sid, "candidate_index": c, "score": float(picker_score[offsets[s] + c])}
            )
            truth_rows.append(
                {"scene_id": sid, "candidate_index": c}
                | {f"p_{code}": float(p_outcome[offsets[s] + c, k]) for k, code in enumerate(CODES)}
            )
        pick_rows.append(
            {
                "pick_id": pick_key(CELL, s + 1),
                "scene_id": sid,
                "attempt_id": s + 1,
                "attempt_stamp": stamp,
                "candidate_index": int(logged[s]),
                "score": float(picker_score[offsets[s] + logged[s]]),
                "tote_id": f"T{s // totes_of}",
                "policy": name,
                "propensity": None if s < unlogged else float(propensity[s]),
                "propensity_source": None if s < unlogged else "logged",
                "policy_epsilon": epsilon,
                "outcome": int(outcome[s]),
                "outcome_code": CODES[outcome[s]],
                "label": bool(outcome[s] == 0),
                "source_id": source,
            }
        )
    for s in range(scenes - repeated, scenes):
        pick_rows.append(pick_rows[s] | {"pick_id": pick_key(CELL, 10_000 + s), "attempt_id": 10_000 + s})
    folder = Partition(CELL, "2026-03-02")
    tables = [("scenes", scene_rows), ("candidates", cand_rows), ("picks", pick_rows)]
    written = {}
    for table, rows in tables + ([("candidate_truth", truth_rows)] if truth else []):
        body = pa.Table.from_pylist(rows, schema=file_schema(table))
        written[table] = root / folder.folder(table) / part_name(source)
        write_atomic(body, written[table], table_layout(table))
    with transaction(root, app_id="tests bandit lake") as tx:  # committed as the ingest commits a source
        for table, path in written.items():
            tx.add(table, [path])
        tx.manifest.record(
            ManifestEntry(source, f"{source}.mcap", 1, "mcap", "ok", {"rows": {"scenes": scenes}})
        )
    return BanditLog(root, scene_ids, offsets, p_outcome, picker_score, logged, propensity, outcome)


def write_scores(log: BanditLog, scorer: Scorer, scores: NDArray[np.float64], *, skip: int = 0) -> None:
    """Write ``scores`` (one per candidate) as the scorer's candidate predictions, leaving the first
    ``skip`` scenes unscored."""
    sizes = np.diff(log.offsets)
    scene = np.repeat(np.array(log.scene_ids, dtype=object), sizes)
    index = np.concatenate([np.arange(k) for k in sizes])
    keep = np.arange(scores.size) >= log.offsets[skip]
    table = pa.table({"scene_id": scene[keep].tolist(), "candidate_index": index[keep]})
    write_candidate_scores(Lake(log.root), scorer.info, table, scores[keep])


def scorer(
    name: str,
    *,
    kind: str = "shallow",
    score_kind: str = "probability",
    split: str | None = None,
    trained_on: frozenset[str] = frozenset(),
) -> Scorer:
    info = ModelInfo(model_id=f"id-{name}", name=name, kind=kind, score_kind=score_kind, split=split)  # type: ignore[arg-type]
    return Scorer(info, TrainingPicks(train=trained_on))
