"""The tamper check cannot be switched off: every weight file a kind reads must be listed and hashed
(``"files": {}`` used to disable weight verification, so another model's ``model.json`` was scored
under the original id), and no listed file may lie outside the folder (a symbolic link to a file
elsewhere was followed, its first byte quoted in the error)."""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pytest

from pickeval.errors import ModelError
from pickeval.models import ShallowModel, read_checkpoint
from pickeval.models.checkpoint import METADATA_FILE
from pickeval.models.predict import load_model
from pickeval.models.training_picks import TRAINING_PICKS_FILE
from tests.adversarial._ckpt import placed, rehashed

if TYPE_CHECKING:
    from pathlib import Path

SECRET = "root:x:0:0:SECRET-LINE\n"


@pytest.mark.parametrize("listed", [[], [TRAINING_PICKS_FILE]], ids=["files {}", "model.json unlisted"])
def test_weights_left_out_of_files_are_refused(
    listed: list[str], shallow_checkpoint: Path, tmp_path: Path
) -> None:
    folder = rehashed(placed(shallow_checkpoint, tmp_path / "ckpt"), files=listed)
    assert "model.json" not in read_checkpoint(folder).files  # the metadata itself checks out
    with (folder / "model.json").open("a") as weights:
        weights.write("\n")  # changed weights, which nothing would check
    for load in (ShallowModel.load, load_model):
        with pytest.raises(ModelError, match=r"shallow weights model\.json are not listed") as err:
            load(folder)
        assert "\n" not in str(err.value) and "retrain it or restore" in str(err.value)


@pytest.mark.parametrize("name", ["model.json", TRAINING_PICKS_FILE, METADATA_FILE])
def test_a_link_out_of_the_folder_is_refused_without_reading_it(
    name: str, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    outside = tmp_path / "elsewhere" / name
    outside.parent.mkdir()
    folder = placed(shallow_checkpoint, tmp_path / "ckpt")

    def link_out(folder: Path) -> None:
        if name == METADATA_FILE:  # the real metadata, moved elsewhere: only the link is wrong
            shutil.move(folder / name, outside)
        else:
            outside.write_text(SECRET)
            (folder / name).unlink()
        (folder / name).symlink_to(outside)

    if name == METADATA_FILE:
        link_out(folder)
    else:
        rehashed(folder, edit=link_out)  # the hashes cover the outside file: only the link is wrong
    with pytest.raises(ModelError, match="symbolic link out of the checkpoint folder") as err:
        load_model(folder)
    message = str(err.value)
    assert "SECRET" not in message and "x:0:0" not in message and "\n" not in message


def test_a_link_inside_the_folder_and_a_linked_folder_still_load(
    shallow_checkpoint: Path, tmp_path: Path
) -> None:
    folder = placed(shallow_checkpoint, tmp_path / "ckpt")
    (folder / "model.json").rename(folder / "model-v1.json")
    (folder / "model.json").symlink_to("model-v1.json")
    link = tmp_path / "current"
    link.symlink_to(folder)
    assert load_model(link).info.model_id == load_model(shallow_checkpoint).info.model_id
