"""The tote floor and the tote's inner rectangle, estimated from one depth image and its segments.

A top-down camera over a tote sees the items (instance pixels), the tote floor between them, the walls
(a rim close to the camera) and, where the tote is smaller than the view, whatever the tote stands on,
which is often a little *farther* than the tote floor (the tote's base lifts the floor off the ground).

1. Background pixels (instance 0, valid depth) within ``floor_band_mm`` of the far end of their depth
   (``floor_percentile``, default the 98th) are the floor candidates: tote floor and outside ground.
2. Candidates that connect to the image border (4-connectivity on a 3-px grid) lie outside the walls;
   the others are the tote floor, and its depth is their median (nearest rank).
3. Where no candidate is enclosed (the tote fills the view, or items hide the floor), the far end
   itself is the floor, and the floor pixels are the candidates within ``floor_tolerance_mm`` of it.
4. The tote rectangle (walls assumed axis-aligned in the image) spans the columns and rows holding at
   least a quarter of the largest count of floor and item pixels per line, to within 3 px. Where
   nothing is found, the image border stands in for the wall.

Assumption: items lie inside the tote; nothing outside the walls is enclosed by them.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pickeval.features.depth import INVALID_DEPTH
from pickeval.features.stats import nearest_rank

GRID = 3  # every 3rd row and column: ~35k samples, percentiles stable to 1 mm
LINE_SHARE = 0.25  # a column (row) is inside the tote with this share of the fullest line's count
_MIN_ENCLOSED = 50  # fewer enclosed floor samples than this: the floor is taken as not enclosed


@dataclass(frozen=True)
class ToteRect:
    """Inner tote rectangle in pixels, ``u0 <= u <= u1`` and ``v0 <= v <= v1``."""

    u0: float
    v0: float
    u1: float
    v1: float
    from_floor: bool  # False: the image frame stood in (nothing found)

    def wall_distance(self, u: float, v: float) -> float:
        """Pixels from ``(u, v)`` to the nearest side; negative outside the rectangle."""
        return float(min(u - self.u0, self.u1 - u, v - self.v0, self.v1 - v))


@dataclass(frozen=True)
class FloorEstimate:
    depth_mm: float  # NaN without valid depth
    enclosed: bool  # True: found as the floor inside the walls (step 2), False: the far end (step 3)
    tote: ToteRect


def estimate_floor(
    depth_mm: np.ndarray,
    instances: np.ndarray | None,
    *,
    percentile: float,
    band_mm: float,
    tolerance_mm: float,
) -> FloorEstimate:
    """The floor depth and the tote rectangle of one scene (see the module docstring)."""
    height, width = depth_mm.shape
    frame = ToteRect(0.0, 0.0, float(width - 1), float(height - 1), from_floor=False)
    # A contiguous copy of the depth grid: the five passes over it below run several times faster than
    # on a strided view. The instance grid is read once, so it is compared on the strided view itself.
    d = np.ascontiguousarray(depth_mm[::GRID, ::GRID])
    valid = d != INVALID_DEPTH
    items = instances[::GRID, ::GRID] != 0 if instances is not None else np.zeros_like(valid)
    background = valid & ~items
    values = d[background] if background.any() else d[valid]
    if values.size == 0:
        return FloorEstimate(float("nan"), False, frame)
    far_end = nearest_rank(values, percentile)
    candidates = background & (d >= far_end - band_mm)
    count, labels = cv2.connectedComponents(candidates.view(np.uint8), connectivity=4)
    enclosing = np.ones(count, dtype=bool)
    for edge in (labels[0], labels[-1], labels[:, 0], labels[:, -1]):
        enclosing[edge] = False
    enclosing[0] = False  # label 0: the pixels that are no candidates
    if count > 1 and enclosing[1:].all():
        enclosed = candidates  # every component is enclosed (the tote fills the view): no lookup
    elif not enclosing.any():
        enclosed = np.zeros_like(candidates)
    elif np.count_nonzero(enclosing) == 1:
        # One enclosed component (the tote floor inside outside ground): its label alone, a quarter of
        # the time of the lookup below.
        enclosed = labels == int(np.flatnonzero(enclosing)[0])
    else:
        # np.take: half the time of boolean fancy indexing by a label image.
        enclosed = candidates & np.take(enclosing, labels)
    if np.count_nonzero(enclosed) >= _MIN_ENCLOSED:
        floor = nearest_rank(d[enclosed], 50.0)
        floor_pixels = enclosed
    else:
        floor = far_end
        floor_pixels = candidates & (np.abs(d.astype(np.float32) - floor) <= tolerance_mm)
    return FloorEstimate(floor, floor_pixels is enclosed, _tote_rect(floor_pixels | items, frame))


def _tote_rect(inside: np.ndarray, frame: ToteRect) -> ToteRect:
    # Summed as bytes into exact 32-bit counts by OpenCV: a sixth of the time of numpy's axis sums.
    counts = inside.view(np.uint8)
    per_col = cv2.reduce(counts, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
    per_row = cv2.reduce(counts, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
    if per_col.max(initial=0) == 0:
        return frame
    cols = np.flatnonzero(per_col >= LINE_SHARE * per_col.max())
    rows = np.flatnonzero(per_row >= LINE_SHARE * per_row.max())
    return ToteRect(
        float(cols[0] * GRID), float(rows[0] * GRID), float(cols[-1] * GRID), float(rows[-1] * GRID), True
    )
