"""``PickAttempt.propensity`` (format 4) reaches ``picks``; logs of older recorders read as documented:
a ``random`` log without the field as 1/K of its scene's candidates (``uniform-by-policy``), any other
policy with nulls; a propensity that no executed choice can have is quarantined."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import pytest

from pickeval.errors import DecodeError
from pickeval.ingest import IngestOptions, ingest
from pickeval.ingest.picks import attempt_values, propensity_columns
from pickeval.lake import Lake
from pickeval.schemas.typestore import ros2_typestore
from tests.support.cell_logs import CANDIDATES_PER_SCENE, any_size_map, write_cell_log
from tests.support.logs import make_attempt

if TYPE_CHECKING:
    from pathlib import Path


def _picks(tmp_path: Path, *, policy: str, older: bool, fmt: str = "ros2-mcap") -> list[dict[str, Any]]:
    name = f"{policy}-{older}-{fmt}"
    bag = tmp_path / name / "logs" / "cell-a" / ("log.bag" if fmt == "ros1" else "log")
    write_cell_log(bag, fmt=fmt, scenes=4, cell_id="cell-a", tote_ids=not older, policy=policy)
    lake = tmp_path / name / "lake"
    ingest([tmp_path / name / "logs"], lake, options=IngestOptions(topic_map=any_size_map(), workers=1))
    assert Lake(lake).table("quarantine").num_rows == 0
    columns = ["policy", "propensity", "propensity_source", "policy_epsilon", "policy_temperature"]
    rows: list[dict[str, Any]] = Lake(lake).table("picks", columns=columns).to_pylist()
    return rows


@pytest.mark.parametrize("fmt", ["ros2-mcap", "ros1"])
def test_an_older_random_log_reads_as_one_over_k_and_an_older_standard_log_as_null(
    tmp_path: Path, fmt: str
) -> None:
    random = _picks(tmp_path, policy="random", older=True, fmt=fmt)
    assert (
        random
        == [
            {
                "policy": "random",
                "propensity": 1.0 / CANDIDATES_PER_SCENE,
                "propensity_source": "uniform-by-policy",
                "policy_epsilon": None,
                "policy_temperature": None,
            }
        ]
        * 4
    )
    standard = _picks(tmp_path, policy="standard", older=True, fmt=fmt)
    assert {(p["propensity"], p["propensity_source"]) for p in standard} == {(None, None)}


def test_a_current_log_that_knows_no_propensity_reads_as_null_or_by_policy(tmp_path: Path) -> None:
    # The support's cell logs NaN (not known): a standard pick is null, a uniform one 1/K.
    assert {p["propensity_source"] for p in _picks(tmp_path, policy="standard", older=False)} == {None}
    uniform = _picks(tmp_path, policy="uniform", older=False)
    assert {(p["propensity"], p["propensity_source"]) for p in uniform} == {
        (1.0 / CANDIDATES_PER_SCENE, "uniform-by-policy")
    }


def test_propensity_columns_of_a_logged_and_of_an_unknown_choice() -> None:
    message = make_attempt(ros2_typestore(), 3, 10_000)
    values = attempt_values(replace(message, propensity=0.25, policy="softmax", policy_temperature=0.5))
    assert (values["propensity"], values["policy_temperature"], values["policy_epsilon"]) == (0.25, 0.5, None)
    assert propensity_columns(values, 7) == {"propensity": 0.25, "propensity_source": "logged"}
    assert attempt_values(replace(message, propensity=1.0000001))["propensity"] == 1.0  # float32 sums
    unknown = attempt_values(replace(message, propensity=float("nan"), policy="random"))
    assert propensity_columns(unknown, 4) == {"propensity": 0.25, "propensity_source": "uniform-by-policy"}
    assert propensity_columns(unknown, None) == {"propensity": None, "propensity_source": None}
    as_json = {"policy": "random", "propensity": None}  # a JSON channel of an older recorder
    assert propensity_columns(as_json, 5)["propensity"] == pytest.approx(0.2)


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5])
def test_a_propensity_outside_zero_one_is_a_malformed_attempt(bad: float) -> None:
    message = replace(make_attempt(ros2_typestore(), 3, 10_000), propensity=bad)
    with pytest.raises(DecodeError, match=r"PickAttempt\.propensity is .*lies in \(0, 1\]"):
        attempt_values(message)
