"""The split store where mutation testing (``make mutation``) found its tests silent: a lake whose
picks carry an empty tote id rather than none (strategy 'tote' must refuse it as it refuses a null),
and the refusal's words."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.errors import LakeError
from pickeval.splits import SplitRule, make_split
from tests.support.pick_lake import START_NS, LoggedScene, write_pick_lake

if TYPE_CHECKING:
    from pathlib import Path

_NS = 1_000_000_000


def test_an_empty_tote_id_is_no_tote_id_and_the_refusal_says_what_to_do(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    scenes = [LoggedScene("cell-b", START_NS + k * 60 * _NS, tote_id="" if k < 3 else "T1") for k in range(5)]
    scenes += [
        LoggedScene("cell-a", START_NS + k * 60 * _NS, tote_id="" if k == 0 else "T2") for k in range(2)
    ]
    write_pick_lake(lake, scenes)
    with pytest.raises(LakeError) as err:
        make_split(lake, name="totes", rule=SplitRule(strategy="tote"))
    assert str(err.value) == (
        f"{lake}: 4 of 7 picks have no tote id (cells: cell-a, cell-b), so strategy 'tote' cannot group "
        "them; split with `--strategy block`, or re-ingest the logs from a recorder that writes "
        "`PickAttempt.tote_id`"
    )
