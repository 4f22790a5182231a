"""Outcome codes of a pick attempt, shared by the cell, the lake and the evaluation."""

from __future__ import annotations

from enum import IntEnum

from pickeval.errors import ConfigError


class Outcome(IntEnum):
    """What happened to a pick attempt; values match the constants of ``PickOutcome.msg``."""

    SUCCESS = 0
    NO_PICK = 1  # target not acquired, left in the tote
    DROP_IN_TOTE = 2  # acquired, then dropped back into the tote
    AMNESTY = 3  # dropped outside the tote; a person must recover it
    MULTIPICK = 4  # more than one item lifted
    MISPICK = 5  # a different item than the target lifted
    DAMAGE = 6  # the item was damaged

    @property
    def code_name(self) -> str:
        """The lower-case name used in logs and tables, e.g. ``drop_in_tote``."""
        return self.name.lower()

    @property
    def is_failure(self) -> bool:
        return self is not Outcome.SUCCESS

    @classmethod
    def from_name(cls, name: str) -> Outcome:
        try:
            return cls[name.upper()]
        except KeyError as err:
            known = ", ".join(o.code_name for o in cls)
            msg = f"unknown outcome code {name!r}; known codes: {known}"
            raise ConfigError(msg) from err


OUTCOME_NAMES: tuple[str, ...] = tuple(o.code_name for o in Outcome)
FAILURE_CODES: tuple[Outcome, ...] = tuple(o for o in Outcome if o.is_failure)

# Relative cost of each failure, used to weigh breakdowns: amnesty and damage need a person.
FAILURE_COST: dict[Outcome, float] = {
    Outcome.NO_PICK: 1.0,
    Outcome.DROP_IN_TOTE: 1.5,
    Outcome.MULTIPICK: 3.0,
    Outcome.MISPICK: 3.0,
    Outcome.AMNESTY: 10.0,
    Outcome.DAMAGE: 10.0,
}
