"""`SplitRule`: how picks are assigned to train / validation / test, as a pure function of each pick.

A role depends only on the pick's own scene, cell, tote and capture time (never on which other picks
exist), so a pick arriving later gets its role by the same rule and no earlier pick ever moves. Picks
that are correlated go to one role together:

- ``scene``: a salted hash of the scene id (default 70 / 15 / 15). Picks of a scene never straddle
  roles, but consecutive scenes of one tote share items and clutter, so neighbouring scenes do.
- ``block``: a salted hash of (cell, time block of ``block_minutes``): whole runs of consecutive scenes
  (a tote holds ``scenes_per_tote`` of them) share a role.
- ``tote``: a salted hash of (cell, tote id): every pick of a tote the cell logged
  (``PickAttempt.tote_id``, the lake's ``picks.tote_id``) shares a role, however long the tote stayed
  and whatever the clock did. A tote id seen again at the same cell is the same group. Logs that name
  no tote cannot be split so.
- ``time``: scenes captured at or after ``test_from`` are test, those from ``validation_from`` on are
  validation, earlier ones train; without ``validation_from`` a block hash draws the validation share
  from the earlier picks. This is how a deployment is judged.
- ``cell``: ``test_cells`` are test, ``validation_cells`` validation, the others train (without
  ``validation_cells`` a block hash draws the validation share from the training cells).

A split by time, by totes or by blocks is the honest default for a claim that a model generalises: a
scene split lets a model see the tote of a test scene in training.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np

from pickeval.config import Range, check_fields
from pickeval.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = ["SplitRule", "Strategy", "parse_instant"]

Strategy = Literal["scene", "block", "tote", "time", "cell"]
Share = Annotated[float, Range(0, 1)]
_NS = 1_000_000_000


def parse_instant(text: str, *, field: str) -> int:
    """ISO 8601 date or date-time (naive = UTC) -> ns since the epoch."""
    try:
        value = datetime.fromisoformat(text)
    except ValueError as err:
        msg = f"{field} = {text!r} is not an ISO 8601 date or time, e.g. 2026-03-04T12:00"
        raise ConfigError(msg) from err
    if value.tzinfo is None:
        value = value.replace(tzinfo=UTC)
    return int(value.timestamp()) * _NS + value.microsecond * 1000


@dataclass(frozen=True)
class SplitRule:
    strategy: Strategy = "scene"
    salt: str = "pickeval-split-1"  # a new salt draws a new split; never re-draw to make a model win
    train: Share = 0.70
    validation: Share = 0.15
    test: Share = 0.15
    block_minutes: Annotated[float, Range(0, 100_000, min_open=True)] = 10.0  # about a tote (45 scenes)
    test_from: str = ""  # time strategy: ISO date or time where the test period starts
    validation_from: str = ""  # time strategy, optional: where the validation period starts
    test_cells: tuple[str, ...] = ()  # cell strategy
    validation_cells: tuple[str, ...] = ()  # cell strategy, optional

    def __post_init__(self) -> None:
        check_fields(self)
        if abs(self.train + self.validation + self.test - 1.0) > 1e-9:
            msg = f"shares train {self.train} + validation {self.validation} + test {self.test} must sum to 1"
            raise ConfigError(msg)
        if self.strategy == "time":
            if not self.test_from:
                msg = "test_from is required by strategy 'time' (--test-from 2026-03-05)"
                raise ConfigError(msg)
            test_ns = parse_instant(self.test_from, field="test_from")
            if (
                self.validation_from
                and parse_instant(self.validation_from, field="validation_from") > test_ns
            ):
                msg = (
                    f"validation_from {self.validation_from} lies after test_from {self.test_from}; "
                    "the validation period comes first"
                )
                raise ConfigError(msg)
        if self.strategy == "cell":
            if not self.test_cells:
                msg = "test_cells is required by strategy 'cell' (--test-cells item-cell-2)"
                raise ConfigError(msg)
            both = set(self.test_cells) & set(self.validation_cells)
            if both:
                msg = f"cells {sorted(both)} are both test and validation cells; name each cell once"
                raise ConfigError(msg)

    def canonical(self) -> str:
        """The rule as canonical JSON: stored with every row, compared when a split is extended."""
        return json.dumps(asdict(self), sort_keys=True, separators=(",", ":"))

    # --- assignment -----------------------------------------------------------------------------------
    def _unit(self, keys: list[str]) -> np.ndarray:
        """A uniform number in [0, 1) per key, from a salted hash (stable across machines and runs)."""
        out = np.empty(len(keys), dtype=np.float64)
        salt = self.salt.encode() + b"|"
        for k, key in enumerate(keys):
            digest = hashlib.blake2b(salt + key.encode(), digest_size=8).digest()
            out[k] = int.from_bytes(digest, "big") / 2.0**64
        return out

    def _by_share(self, keys: list[str], shares: tuple[float, float]) -> np.ndarray:
        """Roles 0 / 1 / 2 (train / validation / test) by hash, the first two with ``shares``."""
        u = self._unit(keys)
        return np.where(u < shares[0], 0, np.where(u < shares[0] + shares[1], 1, 2))

    def _block_keys(self, cells: list[str], stamps_ns: np.ndarray) -> list[str]:
        block = (stamps_ns // int(self.block_minutes * 60 * _NS)).tolist()
        return [f"{cell}|block|{b}" for cell, b in zip(cells, block, strict=True)]

    def _tote_keys(self, cells: list[str], tote_ids: Sequence[str | None] | None) -> list[str]:
        if tote_ids is None or len(tote_ids) != len(cells):
            given = "none" if tote_ids is None else str(len(tote_ids))
            msg = f"strategy 'tote' needs a tote id per pick: {len(cells)} picks, {given} tote ids"
            raise ConfigError(msg)
        missing = sum(1 for t in tote_ids if not t)
        if missing:
            msg = (
                f"strategy 'tote': {missing} of {len(cells)} picks have no tote id; "
                "use --strategy block for logs that do not name their totes"
            )
            raise ConfigError(msg)
        return [f"{cell}|tote|{tote}" for cell, tote in zip(cells, tote_ids, strict=True)]

    def assign(
        self,
        scene_ids: list[str],
        cells: list[str],
        stamps_ns: np.ndarray,
        *,
        tote_ids: Sequence[str | None] | None = None,
    ) -> tuple[np.ndarray, list[str]]:
        """Role index per pick (0 train, 1 validation, 2 test) and the group key that decided it.

        ``tote_ids`` (one per pick) is read by strategy ``tote`` only, which refuses a pick without one.
        """
        if self.strategy == "scene":
            return self._by_share(scene_ids, (self.train, self.validation)), list(scene_ids)
        if self.strategy == "tote":
            totes = self._tote_keys(cells, tote_ids)
            return self._by_share(totes, (self.train, self.validation)), totes
        blocks = self._block_keys(cells, stamps_ns)
        if self.strategy == "block":
            return self._by_share(blocks, (self.train, self.validation)), blocks
        # Validation drawn from the non-test picks keeps the rule's validation : train ratio.
        rest = self.train + self.validation
        held = self._by_share(blocks, (self.train / rest if rest else 1.0, 1.0))  # 0 train, 1 validation
        if self.strategy == "time":
            test_ns = parse_instant(self.test_from, field="test_from")
            roles = np.where(stamps_ns >= test_ns, 2, held)
            if self.validation_from:
                val_ns = parse_instant(self.validation_from, field="validation_from")
                roles = np.where(stamps_ns >= test_ns, 2, np.where(stamps_ns >= val_ns, 1, 0))
            return roles, blocks
        cell_array = np.array(cells, dtype=object)
        is_test = np.isin(cell_array, list(self.test_cells))
        if self.validation_cells:
            is_val = np.isin(cell_array, list(self.validation_cells))
            return np.where(is_test, 2, np.where(is_val, 1, 0)), list(cells)
        return np.where(is_test, 2, held), [
            c if t else b for c, t, b in zip(cells, is_test, blocks, strict=True)
        ]
