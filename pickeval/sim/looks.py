"""How an item looks beyond its shape: a `Look` drawn from its hidden properties with noise, and the
surface maps (albedo, gloss, depth dropout) it paints, attached to the item.

Every pattern is a function of the item's own frame ``(a, b)`` (pixels along and across its long axis)
and of its seed, so it moves and turns with the item from scene to scene; nothing here depends on the
image position or on the class alone. The hints are noisy on purpose: two items of equal porosity show
different weaves, and an item may look fragile and not be (the correlations are measured in the table
of :mod:`pickeval.sim.catalogue`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Visible-side constants of material families (not hidden properties): fibre fuzz of the surface and the
# specular strength of the base material, per class.
BASE_FUZZ: dict[str, float] = {
    "box": 0.03,
    "envelope": 0.03,
    "poly_bag": 0.01,
    "bottle": 0.0,
    "cylinder": 0.01,
    "book": 0.02,
    "plush": 0.12,
    "transparent": 0.0,
    "irregular": 0.05,
}
BASE_GLOSS: dict[str, float] = {
    "box": 0.05,
    "envelope": 0.05,
    "poly_bag": 0.35,
    "bottle": 0.45,
    "cylinder": 0.2,
    "book": 0.1,
    "plush": 0.0,
    "transparent": 0.6,
    "irregular": 0.1,
}
HATCH_CLASSES = ("box", "cylinder", "transparent", "irregular")  # items that carry printed handling marks


@dataclass(frozen=True)
class Look:
    """The visible parameters of one item; the renderer reads these, never the hidden properties."""

    colour: tuple[float, float, float] = (0.6, 0.45, 0.3)  # linear RGB in [0, 1]
    stripes: float = 0.0  # darkening of tape and print stripes along the item's axis
    fuzz: float = 0.0  # amplitude of fine fibre texture (paper, fabric, plush)
    weave: float = 0.0  # amplitude of a woven or mesh pattern
    weave_period_px: float = 4.0
    gloss: float = 0.0  # specular strength of the surface
    streaks: float = 0.0  # gloss streaks of loose film (their pixels also lose depth)
    wrinkles: float = 0.0  # fine shading wrinkles of soft material, below the depth sensor's resolution
    tint: float = 0.0  # darkening of a container by its liquid (0: none seen)
    cap_end: int = 0  # +1 / -1: the end of a bottle that carries the cap; 0: no cap
    hatch: float = 0.0  # a printed handling mark (diagonal hatch), mostly on fragile goods
    glass: bool = False  # glass: see-through, glossy, loses depth
    transparent: bool = False

    @property
    def dark(self) -> bool:
        r, g, b = self.colour
        return 0.2126 * r + 0.7152 * g + 0.0722 * b < 0.12


def _lognormal(rng: np.random.Generator, sigma: float) -> float:
    return float(rng.lognormal(0.0, sigma))


def draw_look(
    rng: np.random.Generator,
    *,
    class_name: str,
    colour: tuple[float, float, float],
    stripes: float,
    porosity: float,
    wrap: float,
    compliance: float,
    fragility: float,
    fill: float,
    glass: bool,
) -> Look:
    """A look whose texture, gloss, tint and marks follow the hidden properties, each with its own noise."""
    container = class_name in ("bottle", "transparent")
    gloss = BASE_GLOSS[class_name] + 0.5 * wrap * _lognormal(rng, 0.3) + (0.35 if glass else 0.0)
    hatched = class_name in HATCH_CLASSES and rng.random() < (0.65 if fragility > 0.4 else 0.06)
    return Look(
        colour=colour,
        stripes=stripes,
        fuzz=BASE_FUZZ[class_name] + 0.35 * porosity * _lognormal(rng, 0.35),
        weave=0.3 * porosity * _lognormal(rng, 0.4),
        weave_period_px=float(max(2.0, 2.5 + 9.0 * porosity + rng.normal(0.0, 1.0))),
        gloss=float(min(gloss, 1.2)),
        streaks=float(wrap * _lognormal(rng, 0.4)),
        wrinkles=float(0.3 * compliance * _lognormal(rng, 0.4)),
        tint=float(np.clip(fill + rng.normal(0.0, 0.15), 0.0, 1.0)) if container else 0.0,
        cap_end=int(rng.choice((-1, 1))) if class_name == "bottle" else 0,
        hatch=0.4 if hatched else 0.0,
        glass=glass,
        transparent=class_name == "transparent",
    )


def _plane_waves(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator, *, count: int, period: tuple[float, float]
) -> np.ndarray:
    """A sum of ``count`` plane waves in the item frame, of random direction and period, in [-1, 1]."""
    out = np.zeros(a.shape, dtype=np.float32)
    for _ in range(count):
        angle = rng.uniform(0, np.pi)
        k = 2 * np.pi / rng.uniform(*period)
        out += np.sin(k * (np.cos(angle) * a + np.sin(angle) * b) + rng.uniform(0, 2 * np.pi))
    return out / np.float32(np.sqrt(count / 2.0) * 2.0)


def surface_maps(
    look: Look, a: np.ndarray, b: np.ndarray, half_length_px: float, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Albedo multiplier, gloss and depth-dropout weight (0..1) on the item-frame grid ``(a, b)``."""
    rng = np.random.default_rng(seed ^ 0x5EED)
    albedo = np.ones(a.shape, dtype=np.float32)
    phase = (seed % 97) * 0.1
    if look.stripes:
        albedo -= 0.55 * look.stripes * (np.sin(a * 0.35 + phase) > 0.6)
    if look.weave:
        k = 2 * np.pi / look.weave_period_px
        albedo += look.weave * np.sin(k * a) * np.sin(k * b)
    if look.fuzz:
        albedo += look.fuzz * _plane_waves(a, b, rng, count=6, period=(1.6, 3.0))
    if look.wrinkles:
        albedo += look.wrinkles * _plane_waves(a, b * 0.4, rng, count=4, period=(5.0, 11.0))
    if look.hatch:
        albedo -= look.hatch * (np.sin((a + b) * 0.9 + phase) > 0.75)
    if look.tint:
        albedo *= 1.0 - 0.45 * look.tint
    if look.cap_end:
        cap = np.abs(a - look.cap_end * 0.85 * half_length_px) < 0.12 * half_length_px
        albedo = np.where(cap, 0.35, albedo)
    gloss = np.full(a.shape, look.gloss, dtype=np.float32)
    dropout = np.zeros(a.shape, dtype=np.float32)
    if look.transparent:
        dropout += 1.0 - 0.6 * look.tint  # liquid behind the wall returns light where the wall does not
    elif look.glass:
        dropout += 0.6
    if look.streaks:
        # Loose film: long specular folds across the item, where the depth sensor loses the surface.
        folds = _plane_waves(a * 0.15, b, rng, count=3, period=(6.0, 14.0))
        streak = np.clip((folds - 0.35) * 3.0, 0.0, 1.0) * np.float32(min(look.streaks, 1.5))
        gloss += streak
        dropout = np.maximum(dropout, 0.7 * np.clip(streak, 0.0, 1.0))
    return albedo.clip(0.05, 1.6).astype(np.float32), gloss, dropout
