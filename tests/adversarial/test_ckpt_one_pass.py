"""One reeval pass over a tree holding one checkpoint of every hostile kind of the checkpoint side
and three good ones: the good ones are evaluated (one of them named in markup), each bad one is
recorded failed with its own reason (a model trained on the frozen test picks as not comparable), a
pretraining folder is skipped, the pass exits 1, and the next pass is quiet."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from pickeval.config.plain_text import markdown_text
from pickeval.errors import EXIT_FAILED, EXIT_OK
from pickeval.evaluate import EvaluationOptions
from pickeval.models import train_shallow
from pickeval.models.checkpoint import METADATA_FILE
from pickeval.reeval import EVALUATED, FAILED, SKIPPED, reevaluate
from pickeval.splits import SplitRule, make_split
from tests.adversarial._ckpt import edit_model_json, placed, rehashed
from tests.support.model_lake import FAST

if TYPE_CHECKING:
    from pathlib import Path

QUICK = EvaluationOptions(n_replicates=50)
MARKUP = "$\\undefinedcmd$ <img src=x onerror=alert(1)> | `x`"  # mathtext, HTML, a Markdown cell


def _metadata(folder: Path, text: str) -> None:
    (folder / METADATA_FILE).write_text(text)


def _build(lake: Path, shallow_checkpoint: Path, tree: Path, outside: Path) -> dict[str, str]:
    """The hostile folders under ``tree``, each with the words its failure must say."""
    for n in range(2):
        (placed(shallow_checkpoint, tree / f"good-{n}") / "notes.txt").write_text(f"good {n}")
    rehashed(placed(shallow_checkpoint, tree / "good-2"), name=MARKUP)
    rehashed(placed(shallow_checkpoint, tree / "pretrain"), kind="deep-pretrain")
    make_split(lake, name="resalted", rule=SplitRule(salt="another-draw"))
    train_shallow(lake, split="resalted", out=tree / "bad-overlap", config=FAST)
    nested = placed(shallow_checkpoint, tree / "bad-nested")
    _metadata(nested, "[" * 100_000 + "]" * 100_000)
    nan = placed(shallow_checkpoint, tree / "bad-nan")
    data = json.loads((nan / METADATA_FILE).read_text())
    data["validation"]["auc"] = float("nan")
    _metadata(nan, json.dumps(data))
    sources = placed(shallow_checkpoint, tree / "bad-sources")
    data = json.loads((sources / METADATA_FILE).read_text())
    data["training_data"]["sources"] = [1, 2]
    _metadata(sources, json.dumps(data))
    unlisted = rehashed(placed(shallow_checkpoint, tree / "bad-unlisted"), files=[])
    with (unlisted / "model.json").open("a") as weights:
        weights.write(" ")
    outside.write_text("root:x:0:0:SECRET\n")

    def link_out(folder: Path) -> None:
        (folder / "model.json").unlink()
        (folder / "model.json").symlink_to(outside)

    rehashed(placed(shallow_checkpoint, tree / "bad-link"), edit=link_out)

    def cyclic(trees: list[dict[str, list[int]]]) -> None:
        next(t for t in trees if len(t["left_children"]) >= 3)["left_children"][1] = 0

    def split_index(trees: list[dict[str, list[int]]]) -> None:
        next(t for t in trees if len(t["left_children"]) >= 3)["split_indices"][0] = 10**6

    edit_model_json(placed(shallow_checkpoint, tree / "bad-cyclic"), cyclic)
    edit_model_json(placed(shallow_checkpoint, tree / "bad-split-index"), split_index)
    return {
        "bad-nested": "nested too deep",
        "bad-nan": "NaN",
        "bad-sources": "'sources'",
        "bad-unlisted": "not listed",
        "bad-link": "symbolic link out of the checkpoint folder",
        "bad-cyclic": "child 0",
        "bad-split-index": "feature 1000000",
        "bad-overlap": "not comparable",
    }


def test_every_hostile_checkpoint_fails_alone_in_one_pass(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    reasons = _build(lake_copy, shallow_checkpoint, tree, tmp_path / "passwd")
    first = reevaluate(lake_copy, tree, split="default", options=QUICK, workers=2)
    by_name = {o.where[0].rsplit("/", 1)[-1]: o for o in first.outcomes}
    assert sorted(by_name) == sorted([*reasons, "good-0", "good-1", "good-2", "pretrain"])
    assert by_name["pretrain"].status == SKIPPED
    for n in range(3):
        assert by_name[f"good-{n}"].status == EVALUATED
    for name, said in reasons.items():
        error = by_name[name].record.error
        assert by_name[name].status == FAILED, name
        assert said in error and "\n" not in error and "SECRET" not in error, (name, error)
    assert first.exit_code == EXIT_FAILED
    board = (tree / "leaderboard.md").read_text()
    assert markdown_text(MARKUP) in board  # the leaderboard was drawn, figures and all, the name escaped
    assert "<img src=x" not in board and "<img src=x" not in (tree / "leaderboard.html").read_text()
    again = reevaluate(lake_copy, tree, split="default", options=QUICK, workers=2)
    assert not again.new and again.exit_code == EXIT_OK
