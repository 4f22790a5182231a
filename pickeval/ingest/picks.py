"""Pick linking: attempts, outcomes and hidden physics of one source -> rows of picks and sim_truth.

An attempt names the capture stamp of its scene; an outcome and a ``sim_truth`` name their attempt
with ``attempt_id``. They are small, so they wait in a :class:`PickLinker` until every scene of the
source is known (:meth:`PickLinker.link`); what cannot be linked becomes a `QuarantineRecord`.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from pickeval.errors import DecodeError
from pickeval.ingest import decode
from pickeval.ingest import quarantine as q
from pickeval.schemas.lake import pick_key
from pickeval.schemas.outcomes import Outcome
from pickeval.schemas.policies import PROPENSITY_LOGGED, PROPENSITY_UNIFORM_BY_POLICY, UNIFORM_POLICIES

if TYPE_CHECKING:
    from collections.abc import Callable


class Message(Protocol):
    """What the assembler needs of a log message (the reader's ``LogMessage``)."""

    @property
    def topic(self) -> str: ...
    @property
    def log_time_ns(self) -> int: ...
    @property
    def message(self) -> Any: ...
    @property
    def offset(self) -> int | None: ...


@dataclass(frozen=True)
class SceneKey:
    """A written scene, as picks refer to it."""

    stamp_ns: int
    scene_id: str
    date: str
    candidate_count: int | None = None  # the candidates its log listed; None: it listed none


@dataclass
class _Linked:
    """An attempt, outcome or truth waiting for :meth:`PickLinker.link`."""

    attempt_id: int
    topic: str
    stamp_ns: int
    offset: int | None
    values: dict[str, Any]


def attempt_values(message: Any) -> dict[str, Any]:
    """The columns of a ``PickAttempt``; ``scene_stamp_ns`` links it and is not a column.

    ``tote_id`` came in format 3: logs of recorders without the field, and cells that leave it empty
    (they do not know the tote), give a null. ``propensity`` and the policy's parameters came in format
    4: absent or NaN give a null (`propensity_columns` then reads a uniform policy's as 1/K).
    """
    return {
        "scene_stamp_ns": decode.stamp_ns(decode.field(message, "scene_stamp")),
        "attempt_stamp": decode.header_stamp_ns(message),
        "policy": str(decode.field(message, "policy")),
        **decode.candidate_values(decode.field(message, "candidate")),
        "cup_x": decode.float_list(decode.field(message, "cup_x")),
        "cup_y": decode.float_list(decode.field(message, "cup_y")),
        "cup_radius": float(decode.field(message, "cup_radius")),
        "tote_id": _optional_text(message, "tote_id"),
        "propensity": _propensity(message),
        "policy_epsilon": _optional_finite(message, "policy_epsilon"),
        "policy_temperature": _optional_finite(message, "policy_temperature"),
    }


def _optional_finite(message: Any, name: str) -> float | None:
    """A float field that older logs lack; absent and NaN (the cell has no value) both read as null."""
    value = _optional_number(message, name)
    return value if value is not None and math.isfinite(value) else None


PROPENSITY_ROUNDING = 1e-6
"""How far past 1 a logged propensity may lie and read as 1: a cell that sums float32 weights."""


def _propensity(message: Any) -> float | None:
    """The logged propensity (format 4), null where not logged; a probability of an executed choice
    lies in (0, 1], anything else is a malformed attempt."""
    value = _optional_finite(message, "propensity")
    if value is None:
        return None
    if not 0.0 < value <= 1.0 + PROPENSITY_ROUNDING:
        msg = f"PickAttempt.propensity is {value!r}: the probability of an executed choice lies in (0, 1]"
        raise DecodeError(msg)
    return min(value, 1.0)


def propensity_columns(values: dict[str, Any], candidate_count: int | None) -> dict[str, Any]:
    """``propensity`` and ``propensity_source`` of a pick (see `pickeval.schemas.policies`): as logged,
    else 1/K for a uniform policy over the K candidates its scene logged, else null."""
    logged = values["propensity"]
    if logged is not None:
        return {"propensity": logged, "propensity_source": PROPENSITY_LOGGED}
    if values["policy"] in UNIFORM_POLICIES and candidate_count:
        return {"propensity": 1.0 / candidate_count, "propensity_source": PROPENSITY_UNIFORM_BY_POLICY}
    return {"propensity": None, "propensity_source": None}


def outcome_values(message: Any) -> dict[str, Any]:
    return {
        "code": int(decode.field(message, "code")),
        "code_name": str(decode.field(message, "code_name")),
        "outcome_stamp": decode.header_stamp_ns(message),
        "lifted_instance_ids": decode.int_list(decode.field(message, "lifted_instance_ids")),
        "duration": float(decode.field(message, "duration")),
    }


# Lake column <- SimTruth field added after format 1 (the target's hidden properties and p_success_benign
# in format 2, p_rider in format 3): logs written before carry no such fields, their rows hold nulls.
TARGET_PROPERTY_FIELDS: dict[str, str] = {
    "target_class": "target_class",
    "porosity": "porosity",
    "wrap": "wrap",
    "mass_kg": "mass",
    "nominal_mass_kg": "nominal_mass",
    "com_x_m": "com_x",
    "com_y_m": "com_y",
    "com_pick_distance_m": "com_pick_distance",
    "compliance": "compliance",
    "fragility": "fragility",
    "fill": "fill",
    "p_success_benign": "p_success_benign",
    "p_rider": "p_rider",
}


def _optional_field(message: Any, name: str) -> Any:
    """A field that logs of older recorders lack (None there), of a decoded message or a JSON dict."""
    return message.get(name) if isinstance(message, dict) else getattr(message, name, None)


def _optional_number(message: Any, name: str) -> float | None:
    value = _optional_field(message, name)
    return None if value is None else float(value)


def _optional_text(message: Any, name: str) -> str | None:
    """A string field that older logs lack; absent and empty both read as null (not known)."""
    value = _optional_field(message, name)
    return str(value) if value else None


def truth_values(message: Any) -> dict[str, Any]:
    properties = {col: _optional_number(message, name) for col, name in TARGET_PROPERTY_FIELDS.items()}
    if properties["target_class"] is not None:
        properties["target_class"] = int(properties["target_class"])
    return {
        **properties,
        "target_item": int(decode.field(message, "target_item")),
        "cup_seal": decode.float_list(decode.field(message, "cup_seal")),
        "cup_item": decode.int_list(decode.field(message, "cup_item")),
        "lift_force": float(decode.field(message, "lift_force")),
        "required_force": float(decode.field(message, "required_force")),
        "force_margin": float(decode.field(message, "force_margin")),
        "torque_margin": float(decode.field(message, "torque_margin")),
        "lifted_items": decode.int_list(decode.field(message, "lifted_items")),
        "p_success": float(decode.field(message, "p_success")),
        "code_name": str(decode.field(message, "code_name")),
    }


def scene_near(
    stamp: int, scenes: list[SceneKey], stamps: list[int], *, tolerance_ns: int
) -> SceneKey | None:
    """The scene (of ``scenes``, sorted by ``stamps``) whose capture stamp is within ``tolerance_ns`` of
    ``stamp``, the scene a message naming that stamp belongs to; None when there is none."""
    i = bisect.bisect_left(stamps, stamp)
    for j in (i, i - 1, i + 1):
        if 0 <= j < len(stamps) and abs(stamps[j] - stamp) <= tolerance_ns:
            return scenes[j]
    return None


class PickLinker:
    """Collects the attempts, outcomes and truths of one source and links them to its scenes.

    ``accept(message, item)`` is the scene assembler's cell check (it quarantines what it refuses);
    rows go to ``emit(table, row)`` and quarantine records to ``quarantine(record)``. Decoders raise
    `decode.DecodeError` for a malformed message, which the caller quarantines.
    """

    def __init__(
        self,
        *,
        cell_id: str,
        source_id: str,
        tolerance_ns: int,
        accept: Callable[[Any, Message], bool],
        emit: Callable[[str, dict[str, Any]], None],
        quarantine: Callable[[q.QuarantineRecord], None],
    ) -> None:
        self._cell_id = cell_id
        self._source_id = source_id
        self._tolerance = tolerance_ns
        self._accept = accept
        self._emit = emit
        self._quarantine = quarantine
        self._attempts: dict[int, _Linked] = {}
        self._outcomes: dict[int, _Linked] = {}
        self._truths: dict[int, _Linked] = {}

    # --- intake -------------------------------------------------------------------------------------
    def add_attempt(self, item: Message) -> None:
        if self._accept(item.message, item):
            self._add(self._attempts, item, attempt_values(item.message))

    def add_outcome(self, item: Message) -> None:
        values = outcome_values(item.message)
        if self._accept(item.message, item):
            self._add(self._outcomes, item, values)

    def add_truth(self, item: Message) -> None:
        values = truth_values(item.message)
        if self._accept(item.message, item):
            self._add(self._truths, item, values)

    def _add(self, into: dict[int, _Linked], item: Message, values: dict[str, Any]) -> None:
        message = item.message
        attempt_id = int(decode.field(message, "attempt_id"))
        stamp = decode.header_stamp_ns(message)
        if attempt_id in into:
            first = into[attempt_id]
            reason = f"second message for attempt {attempt_id} (first at offset {first.offset})"
            self._quarantine(q.QuarantineRecord(q.DUPLICATE, reason, item.topic, stamp, item.offset))
            return
        into[attempt_id] = _Linked(attempt_id, item.topic, stamp, item.offset, values)

    # --- linking ------------------------------------------------------------------------------------
    def link(self, scenes: list[SceneKey]) -> list[str]:
        """Emit a pick (and its truth) per linkable attempt; quarantine the rest; return the pick ids."""
        scenes = sorted(scenes, key=lambda s: s.stamp_ns)
        stamps = [s.stamp_ns for s in scenes]
        pick_ids = []
        for attempt_id in sorted(self._attempts):
            pick_id = self._link_attempt(self._attempts[attempt_id], scenes, stamps)
            if pick_id is not None:
                pick_ids.append(pick_id)
        for outcome in self._outcomes.values():
            reason = f"outcome of attempt {outcome.attempt_id}, which is not in this source"
            self._quarantine_linked(q.ORPHAN_OUTCOME, reason, outcome)
        for truth in self._truths.values():
            reason = f"sim truth of attempt {truth.attempt_id}, which did not become a pick"
            self._quarantine_linked(q.ORPHAN_SIM_TRUTH, reason, truth)
        return pick_ids

    def _quarantine_linked(self, kind: str, reason: str, linked: _Linked) -> None:
        self._quarantine(q.QuarantineRecord(kind, reason, linked.topic, linked.stamp_ns, linked.offset))

    def _link_attempt(self, attempt: _Linked, scenes: list[SceneKey], stamps: list[int]) -> str | None:
        values = attempt.values
        scene = scene_near(values["scene_stamp_ns"], scenes, stamps, tolerance_ns=self._tolerance)
        if scene is None:
            wanted = values["scene_stamp_ns"]
            reason = f"attempt {attempt.attempt_id}: no scene with capture stamp {wanted} in this source"
            self._quarantine_linked(q.ORPHAN_ATTEMPT, reason, attempt)
            return None  # its outcome and truth stay unlinked and are quarantined as orphans
        outcome = self._outcomes.pop(attempt.attempt_id, None)
        if outcome is None:
            reason = f"attempt {attempt.attempt_id} has no outcome in this source"
            self._quarantine_linked(q.MISSING_OUTCOME, reason, attempt)
            return None
        try:
            code = Outcome(outcome.values["code"])
        except ValueError:
            code = None
        if code is None or code.code_name != outcome.values["code_name"]:
            number, name = outcome.values["code"], outcome.values["code_name"]
            reason = f"outcome code {number} named {name!r} is not a known code"
            self._quarantine_linked(q.BAD_OUTCOME, reason, outcome)
            self._quarantine_linked(
                q.MISSING_OUTCOME, f"attempt {attempt.attempt_id}: its outcome is invalid", attempt
            )
            return None
        pick_id = pick_key(self._cell_id, attempt.attempt_id)
        part = {"cell_id": self._cell_id, "date": scene.date}
        pick = {k: v for k, v in values.items() if k != "scene_stamp_ns"}
        pick.update(propensity_columns(values, scene.candidate_count))
        self._emit(
            "picks",
            {
                **part,
                **pick,
                "pick_id": pick_id,
                "scene_id": scene.scene_id,
                "attempt_id": attempt.attempt_id,
                "outcome_stamp": outcome.values["outcome_stamp"],
                "outcome": int(code),
                "outcome_code": code.code_name,
                "label": code is Outcome.SUCCESS,
                "lifted_instance_ids": outcome.values["lifted_instance_ids"],
                "duration": outcome.values["duration"],
                "source_id": self._source_id,
            },
        )
        truth = self._truths.pop(attempt.attempt_id, None)
        if truth is not None:
            self._emit(
                "sim_truth", {**part, **truth.values, "pick_id": pick_id, "attempt_id": attempt.attempt_id}
            )
        return pick_id
