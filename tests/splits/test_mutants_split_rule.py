"""The refusals of `SplitRule` word for word, and the one boundary its tests left open
(``validation_from`` equal to ``test_from``), where mutation testing (``make mutation``) found the
tests matching only the start of a message, or not the field a bad instant is reported under."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from pickeval.errors import ConfigError
from pickeval.splits.rule import SplitRule


def _refusal(**fields: object) -> str:
    with pytest.raises(ConfigError) as err:
        SplitRule(**fields)  # type: ignore[arg-type]
    return str(err.value)


def test_the_time_rule_without_test_from_is_refused_word_for_word() -> None:
    assert _refusal(strategy="time") == "test_from is required by strategy 'time' (--test-from 2026-03-05)"


def test_the_cell_rule_without_test_cells_is_refused_word_for_word() -> None:
    assert _refusal(strategy="cell") == "test_cells is required by strategy 'cell' (--test-cells item-cell-2)"


@pytest.mark.parametrize("field", ["test_from", "validation_from"])
def test_an_instant_that_is_not_iso_is_reported_under_its_field(field: str) -> None:
    fields = {"test_from": "2026-03-05", field: "next tuesday"}
    assert _refusal(strategy="time", **fields) == (
        f"{field} = 'next tuesday' is not an ISO 8601 date or time, e.g. 2026-03-04T12:00"
    )


def test_validation_after_test_is_refused_word_for_word() -> None:
    message = _refusal(strategy="time", test_from="2026-03-05", validation_from="2026-03-06")
    assert message == (
        "validation_from 2026-03-06 lies after test_from 2026-03-05; the validation period comes first"
    )


def test_validation_from_equal_to_test_from_is_accepted() -> None:
    # An empty validation period is a choice, not an error: every earlier pick is train.
    rule = SplitRule(strategy="time", test_from="2026-03-05T06:00", validation_from="2026-03-05T06:00")
    assert rule.validation_from == rule.test_from


def test_cells_named_twice_are_refused_word_for_word() -> None:
    message = _refusal(strategy="cell", test_cells=("b", "a"), validation_cells=("a", "b", "c"))
    assert message == "cells ['a', 'b'] are both test and validation cells; name each cell once"


def test_shares_not_summing_to_one_are_refused_word_for_word() -> None:
    message = _refusal(train=0.7, validation=0.2, test=0.2)
    assert message == "shares train 0.7 + validation 0.2 + test 0.2 must sum to 1"


def _hashed_roles(salt: str, keys: list[str], train: float, validation: float) -> list[int]:
    """The documented assignment, rebuilt: u = BLAKE2b-64 of "salt|key" (big-endian) / 2^64, then
    train below the train share, validation below train + validation, test above."""
    roles = []
    for key in keys:
        digest = hashlib.blake2b(f"{salt}|{key}".encode(), digest_size=8).digest()
        u = int.from_bytes(digest, "big") / 2.0**64
        roles.append(0 if u < train else 1 if u < train + validation else 2)
    return roles


def test_a_scene_rule_assigns_by_the_salted_hash_of_each_scene() -> None:
    """A stored split is extended by the same rule: the hash is part of the format, so any change
    to it would give the new picks of an old scene another role than the scene's."""
    rule = SplitRule(strategy="scene", salt="s1")
    scenes = [f"scene-{i}" for i in range(300)]
    roles, keys = rule.assign(scenes, ["c"] * 300, np.zeros(300, dtype=np.int64))
    assert keys == scenes
    assert roles.tolist() == _hashed_roles("s1", scenes, 0.70, 0.15)
    assert set(roles.tolist()) == {0, 1, 2}


def test_a_block_rule_assigns_every_role_by_the_hash_of_its_cell_and_block() -> None:
    rule = SplitRule(strategy="block", block_minutes=10.0, train=0.6, validation=0.2, test=0.2)
    minute = 60 * 10**9
    stamps = np.arange(400, dtype=np.int64) * 7 * minute  # a block every 10 minutes, 7 minutes apart
    cells = ["east" if i % 2 else "west" for i in range(400)]
    roles, keys = rule.assign([f"s{i}" for i in range(400)], cells, stamps)
    assert keys == [f"{c}|block|{int(t) // (10 * minute)}" for c, t in zip(cells, stamps, strict=True)]
    assert roles.tolist() == _hashed_roles(rule.salt, keys, 0.6, 0.2)
    assert set(roles.tolist()) == {0, 1, 2}


def test_the_canonical_form_is_compact_json_with_sorted_keys() -> None:
    """Stored with every split row and compared when a split is extended: its spelling is part of
    the lake's format."""
    assert SplitRule().canonical() == (
        '{"block_minutes":10.0,"salt":"pickeval-split-1","strategy":"scene","test":0.15,'
        '"test_cells":[],"test_from":"","train":0.7,"validation":0.15,"validation_cells":[],'
        '"validation_from":""}'
    )


def test_a_time_rule_that_tests_on_every_later_pick_puts_the_earlier_ones_in_train() -> None:
    """Shares 0 / 0 / 1: no validation : train ratio to keep, so every pick before test_from trains."""
    rule = SplitRule(strategy="time", train=0.0, validation=0.0, test=1.0, test_from="2026-03-04T12:00")
    cut = SplitRule(strategy="time", test_from="2026-03-04T12:00")
    stamps = np.array([0, 10**18, 2 * 10**18], dtype=np.int64)  # 1970, 2001, 2033
    roles, _ = rule.assign(["a", "b", "c"], ["c1"] * 3, stamps)
    assert roles.tolist() == [0, 0, 2]
    assert cut.assign(["a", "b", "c"], ["c1"] * 3, stamps)[0].tolist()[2] == 2


def test_a_cell_rule_names_the_cell_as_the_key_of_its_test_picks_and_the_block_of_the_others() -> None:
    rule = SplitRule(strategy="cell", test_cells=("east",))
    minute = 60 * 10**9
    stamps = np.array([0, 25 * minute, 0, 25 * minute], dtype=np.int64)
    roles, keys = rule.assign(["a", "b", "c", "d"], ["east", "east", "west", "west"], stamps)
    assert roles.tolist()[:2] == [2, 2]
    assert 2 not in roles.tolist()[2:]
    assert keys == ["east", "east", "west|block|0", "west|block|2"]
