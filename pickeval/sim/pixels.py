"""Nearest-pixel lookups shared by the picker (on the observation) and the physics (on the truth)."""

from __future__ import annotations

import numpy as np


def sample_nearest(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``image`` at the pixels nearest to ``(u, v)``, clamped to the image; any shape of ``u`` and ``v``."""
    h, w = image.shape[:2]
    # np.minimum/np.maximum rather than np.clip: the lookups are small and np.clip's overhead dominates.
    ui = np.minimum(np.maximum(np.rint(u), 0), w - 1).astype(np.intp)
    vi = np.minimum(np.maximum(np.rint(v), 0), h - 1).astype(np.intp)
    picked: np.ndarray = image[vi, ui]
    return picked
