"""Split rules pinned where mutation testing (``make mutation``) found them unpinned: instants with
fractions of a second and time zones, the tote rule's refusals word for word, the report's table, and
the names of the stored splits."""

from __future__ import annotations

import time
from datetime import UTC, datetime, timedelta, timezone
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.errors import ConfigError
from pickeval.splits import SplitRule, list_splits, make_split, read_split, split_rule
from pickeval.splits.rule import parse_instant
from pickeval.splits.store import SplitReport
from tests.support.pick_lake import START_NS, LoggedScene, write_pick_lake

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

_NS = 1_000_000_000


EPOCH = datetime(1970, 1, 1, tzinfo=UTC)


def _ns(value: datetime) -> int:
    return (value - EPOCH) // timedelta(microseconds=1) * 1000


@pytest.fixture
def local_zone_not_utc(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """A naive instant must not be read in the machine's zone (CI's is UTC, which would hide it)."""
    monkeypatch.setenv("TZ", "America/New_York")
    time.tzset()
    yield
    monkeypatch.undo()
    time.tzset()


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("2026-03-04", datetime(2026, 3, 4, tzinfo=UTC)),
        ("2026-03-04T06:30:15.250000", datetime(2026, 3, 4, 6, 30, 15, 250000, tzinfo=UTC)),  # naive = UTC
        ("2026-03-04T08:30:15.000001+02:00", datetime(2026, 3, 4, 6, 30, 15, 1, tzinfo=UTC)),
        ("2026-03-04T01:00-05:00", datetime(2026, 3, 4, 1, 0, tzinfo=timezone(timedelta(hours=-5)))),
    ],
)
@pytest.mark.usefixtures("local_zone_not_utc")
def test_an_instant_is_exact_to_the_microsecond_in_any_zone(text: str, expected: datetime) -> None:
    assert parse_instant(text, field="test_from") == _ns(expected)


def test_a_time_rule_puts_a_pick_a_microsecond_after_test_from_in_test() -> None:
    rule = SplitRule(strategy="time", test_from="2026-03-04T06:00:00.000001+00:00")
    cut = _ns(datetime(2026, 3, 4, 6, 0, 0, 1, tzinfo=UTC))
    stamps = np.array([cut - 1000, cut, cut + 1000], dtype=np.int64)  # 1 us before, at, after
    roles, _ = rule.assign(["a", "b", "c"], ["cell"] * 3, stamps)
    assert roles[1:].tolist() == [2, 2]
    assert roles[0] != 2


def test_the_tote_rule_says_how_many_tote_ids_it_was_given() -> None:
    rule = SplitRule(strategy="tote")
    stamps = np.zeros(3, np.int64)
    with pytest.raises(ConfigError) as err:
        rule.assign(["a", "b", "c"], ["c"] * 3, stamps)
    assert str(err.value) == "strategy 'tote' needs a tote id per pick: 3 picks, none tote ids"
    with pytest.raises(ConfigError) as err:
        rule.assign(["a", "b", "c"], ["c"] * 3, stamps, tote_ids=["T1", "T2"])
    assert str(err.value) == "strategy 'tote' needs a tote id per pick: 3 picks, 2 tote ids"
    with pytest.raises(ConfigError) as err:
        rule.assign(["a", "b", "c"], ["c"] * 3, stamps, tote_ids=["T1", "", "T2"])
    assert str(err.value) == (
        "strategy 'tote': 1 of 3 picks have no tote id; "
        "use --strategy block for logs that do not name their totes"
    )


def test_a_report_table_has_a_row_per_role_with_zero_for_an_empty_one() -> None:
    report = SplitReport(
        "mine", SplitRule(strategy="block"), added=7, existing=0, roles={"train": 5, "test": 2}
    )
    assert report.to_arrow().to_pylist() == [
        {"split": "mine", "strategy": "block", "role": "train", "picks": 5},
        {"split": "mine", "strategy": "block", "role": "validation", "picks": 0},
        {"split": "mine", "strategy": "block", "role": "test", "picks": 2},
    ]


@pytest.mark.parametrize(
    ("strategy", "hint"),
    [
        ("scene", ""),
        ("block", " (shorter --block-minutes make more blocks)"),
        ("tote", " (too few totes for the shares)"),
    ],
)
def test_a_report_says_which_roles_are_empty_and_what_to_change(strategy: str, hint: str) -> None:
    report = SplitReport("mine", SplitRule(strategy=strategy), added=3, existing=4, roles={"train": 7})  # type: ignore[arg-type]
    assert report.lines() == [
        f"split mine ({strategy}): 3 picks assigned, 4 kept",
        "roles: train 7, validation 0, test 0",
        f"warning: no picks in role(s) validation, test{hint}",
    ]
    full = SplitReport(
        "mine", SplitRule(), added=3, existing=0, roles={"train": 1, "validation": 1, "test": 1}
    )
    assert full.lines() == [
        "split mine (scene): 3 picks assigned, 0 kept",
        "roles: train 1, validation 1, test 1",
    ]


def test_the_stored_splits_are_listed_read_by_role_and_keep_their_rule(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    write_pick_lake(lake, [LoggedScene("cell-a", START_NS + k * 60 * _NS, picks=2) for k in range(40)])
    assert list_splits(lake) == []
    make_split(lake, name="zeta")
    block = SplitRule(strategy="block", block_minutes=5.0)
    make_split(lake, name="alpha", rule=block)
    assert list_splits(lake) == ["alpha", "zeta"]
    assert split_rule(lake, "alpha") == block
    everything = read_split(lake, "zeta")
    test = read_split(lake, "zeta", role="test")
    assert set(test.column("role").to_pylist()) == {"test"}
    assert test.num_rows == everything.column("role").to_pylist().count("test") > 0
    with pytest.raises(ConfigError) as err:
        read_split(lake, "alpha", role="holdout")
    assert str(err.value) == "role 'holdout': must be one of train, validation, test"
    with pytest.raises(ConfigError, match=r"no split 'beta' \(splits: alpha, zeta\)"):
        read_split(lake, "beta")


def test_a_split_of_one_pick_is_read(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    write_pick_lake(lake, [LoggedScene("cell-a", START_NS)])
    make_split(lake, name="one")
    assert read_split(lake, "one").num_rows == 1


def test_a_report_counts_the_roles_of_its_own_split_only(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    write_pick_lake(lake, [LoggedScene("cell-a", START_NS + k * 60 * _NS, picks=2) for k in range(40)])
    first = make_split(lake)  # the default name
    second = make_split(lake, name="other", rule=SplitRule(salt="another draw"))
    assert list_splits(lake) == ["default", "other"]
    for report, name in ((first, "default"), (second, "other")):
        roles = read_split(lake, name).column("role").to_pylist()
        assert report.name == name
        assert report.added == 80
        assert report.roles == {role: roles.count(role) for role in ("train", "validation", "test")}
    again = make_split(lake, name="other", rule=SplitRule(salt="another draw"))
    assert (again.added, again.existing, again.roles) == (0, 80, second.roles)


def test_another_rule_under_a_name_and_a_bad_name_are_refused_word_for_word(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    write_pick_lake(lake, [LoggedScene("cell-a", START_NS + k * 60 * _NS) for k in range(10)])
    make_split(lake, name="mine")
    with pytest.raises(ConfigError) as err:
        make_split(lake, name="mine", rule=SplitRule(strategy="block"))
    assert str(err.value) == (
        f"split 'mine' exists with another rule ({SplitRule().canonical()}); a split never moves "
        "its picks: choose a new --name for the new rule"
    )
    with pytest.raises(ConfigError) as err:
        make_split(lake, name="../escape")
    assert str(err.value) == (
        "split name '../escape': use 1-64 letters, digits, '-' or '_', starting with a letter or digit"
    )
