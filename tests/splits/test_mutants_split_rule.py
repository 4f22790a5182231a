"""The refusals of `SplitRule` word for word, and the one boundary its tests left open
(``validation_from`` equal to ``test_from``), where mutation testing (``make mutation``) found the
tests matching only the start of a message, or not the field a bad instant is reported under."""

from __future__ import annotations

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
