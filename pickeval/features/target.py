"""Where the target item is in the instance image: its bounding box and mask."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["TargetRegion", "locate_target"]


@dataclass(frozen=True)
class TargetRegion:
    """The target's bounding box ``[x0, x1) x [y0, y1)`` at native resolution and its local mask."""

    x0: int
    y0: int
    x1: int
    y1: int
    mask: np.ndarray  # uint8 0/1 over the bounding box

    @property
    def area(self) -> int:
        return int(np.count_nonzero(self.mask))


def locate_target(instances: np.ndarray, target: int) -> TargetRegion | None:
    """The target's bounding box and mask; ``None`` when the instance image has no such pixel."""
    full = (instances == target).view(np.uint8)
    x, y, w, h = cv2.boundingRect(full)
    if w == 0 or h == 0:
        return None
    return TargetRegion(x0=x, y0=y, x1=x + w, y1=y + h, mask=full[y : y + h, x : x + w].copy())
