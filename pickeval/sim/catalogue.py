"""Items of the synthetic cell: 9 semantic classes, their shapes and their hidden physical properties.

Every item has a visible side (footprint, top surface, colour, texture) and a hidden side (mass, centre of
mass, porosity, fragility, compliance) that the images only hint at: plush is fuzzy *and* porous, film bags
are glossy *and* wrinkled, books are small *and* heavy. Sizes are at the tote floor (metres); shapes are
rasterised on the image grid at ``metres_per_pixel``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from pickeval.schemas.classes import CLASS_INDEX, SEMANTIC_CLASSES

SHAPES = ("box", "ellipse", "cylinder_lying", "disk", "blob")


@dataclass
class Item:
    """One physical item. Pose (``u``, ``v``, ``theta``) changes when the item is dropped or nudged."""

    uid: int
    semantic_class: int
    shape: str
    length_m: float  # along the item's own x axis
    width_m: float
    height_m: float
    mass_kg: float
    com_offset_m: tuple[float, float]  # centre of mass in the item frame, from the footprint centre
    porosity: float  # 0 airtight .. 1 no vacuum holds
    fragility: float  # 0 robust .. 1 breaks easily
    compliance: float  # 0 rigid .. 1 conforms to a cup
    roughness_m: float  # amplitude of surface bumps and wrinkles
    colour: tuple[float, float, float]  # linear RGB in [0, 1]
    texture: float  # amplitude of fine texture (fuzz, print)
    stripes: float  # amplitude of tape/print stripes
    transparent: bool
    seed: int
    u: float = 0.0
    v: float = 0.0
    theta: float = 0.0
    _cache: dict[tuple[float, float], tuple[np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=dict, repr=False
    )

    @property
    def class_name(self) -> str:
        return SEMANTIC_CLASSES[self.semantic_class]

    @property
    def dark(self) -> bool:
        r, g, b = self.colour
        return 0.2126 * r + 0.7152 * g + 0.0722 * b < 0.12

    def raster(self, metres_per_pixel: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Footprint mask, top-surface profile (m above the item's base) and print shade (0..1 darkening
        of tape and print stripes along the item's axis), in a window centred on the item."""
        key = (round(self.theta, 6), metres_per_pixel)
        if key not in self._cache:
            self._cache.clear()
            self._cache[key] = _rasterise(self, metres_per_pixel)
        return self._cache[key]

    def com_pixel(self, metres_per_pixel: float) -> tuple[float, float]:
        """Image position of the centre of mass."""
        dx, dy = self.com_offset_m
        c, s = np.cos(self.theta), np.sin(self.theta)
        return (
            self.u + (c * dx - s * dy) / metres_per_pixel,
            self.v + (s * dx + c * dy) / metres_per_pixel,
        )


def _smooth_noise(shape: tuple[int, int], cells: int, rng: np.random.Generator) -> np.ndarray:
    """Band-limited noise in [-1, 1]: a coarse random grid upsampled with cubic interpolation."""
    coarse = rng.uniform(-1, 1, size=(max(2, cells), max(2, cells))).astype(np.float32)
    return cv2.resize(coarse, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC).clip(-1, 1)


def _rasterise(item: Item, mpp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    half_l = item.length_m / 2 / mpp
    half_w = item.width_m / 2 / mpp
    radius = int(np.ceil(np.hypot(half_l, half_w))) + 2
    grid = np.arange(-radius, radius + 1, dtype=np.float32)
    uu, vv = np.meshgrid(grid, grid)
    c, s = np.cos(item.theta), np.sin(item.theta)
    a = c * uu + s * vv  # item frame, pixels
    b = -s * uu + c * vv
    rng = np.random.default_rng(item.seed)
    bumps = _smooth_noise(uu.shape, 6, rng)
    h = item.height_m
    if item.shape == "box":
        mask = (np.abs(a) <= half_l) & (np.abs(b) <= half_w)
        edge = np.minimum(half_l - np.abs(a), half_w - np.abs(b))
        profile = h - np.clip(2.0 - edge, 0, 2.0) * 0.002  # a 2-pixel bevel
    elif item.shape == "ellipse":
        r2 = (a / half_l) ** 2 + (b / half_w) ** 2
        mask = r2 <= 1.0
        profile = h * np.sqrt(np.clip(1.0 - r2, 0, 1)) ** 0.6
    elif item.shape == "cylinder_lying":
        rad = half_w
        ends = np.clip(np.abs(a) - (half_l - rad * 0.3), 0, None)
        r2 = (b / rad) ** 2 + (ends / (rad * 0.3 + 1e-6)) ** 2
        mask = r2 <= 1.0
        profile = (item.width_m / 2) * (1.0 + np.sqrt(np.clip(1.0 - r2, 0, 1)))
    elif item.shape == "disk":
        r2 = (uu**2 + vv**2) / half_l**2
        mask = r2 <= 1.0
        profile = np.full_like(uu, h)
    else:  # blob: the union of three random ellipses
        mask = np.zeros(uu.shape, dtype=bool)
        dome = np.zeros(uu.shape, dtype=np.float32)
        for _ in range(3):
            oa, ob = rng.uniform(-0.4, 0.4) * half_l, rng.uniform(-0.4, 0.4) * half_w
            sa, sb = rng.uniform(0.45, 0.65) * half_l, rng.uniform(0.45, 0.7) * half_w
            r2 = ((a - oa) / sa) ** 2 + ((b - ob) / sb) ** 2
            mask |= r2 <= 1.0
            dome = np.maximum(dome, np.sqrt(np.clip(1.0 - r2, 0, 1)))
        profile = h * (0.35 + 0.65 * dome)
    profile = profile + item.roughness_m * bumps
    profile = np.where(mask, np.clip(profile, 0.002, None), 0.0).astype(np.float32)
    phase = (item.seed % 97) * 0.1
    shade = (
        (item.stripes * (np.sin(a * 0.35 + phase) > 0.6)).astype(np.float32)
        if item.stripes
        else np.zeros_like(a)
    )
    return mask, profile, shade


# Per class: shape, size ranges (m), density or mass range, hidden property ranges, look.
# Values are plausible for retail items; the "packages" variant scales some of them (see _PACKAGE_TWEAKS).
_CLASS_SPECS: dict[str, dict[str, Any]] = {
    "box": dict(
        shape="box",
        length=(0.08, 0.26),
        width=(0.06, 0.18),
        height=(0.04, 0.14),
        density=(90, 380),
        porosity=(0.0, 0.05),
        fragility=(0.0, 0.35),
        compliance=(0.05, 0.15),
        roughness=(0.0003, 0.001),
        com=0.18,
        texture=0.04,
        stripes=0.35,
    ),
    "envelope": dict(
        shape="box",
        length=(0.15, 0.32),
        width=(0.11, 0.23),
        height=(0.004, 0.016),
        mass=(0.04, 0.35),
        porosity=(0.02, 0.2),
        fragility=(0.0, 0.05),
        compliance=(0.5, 0.8),
        roughness=(0.0005, 0.002),
        com=0.1,
        texture=0.02,
        stripes=0.1,
    ),
    "poly_bag": dict(
        shape="ellipse",
        length=(0.14, 0.32),
        width=(0.10, 0.22),
        height=(0.025, 0.08),
        mass=(0.08, 0.9),
        porosity=(0.0, 0.05),
        fragility=(0.02, 0.15),
        compliance=(0.7, 0.95),
        roughness=(0.0015, 0.004),
        com=0.12,
        texture=0.03,
        stripes=0.0,
    ),
    "bottle": dict(
        shape="cylinder_lying",
        length=(0.15, 0.28),
        width=(0.055, 0.09),
        height=(0.0, 0.0),
        mass=(0.25, 1.3),
        porosity=(0.0, 0.0),
        fragility=(0.05, 0.6),
        compliance=(0.0, 0.1),
        roughness=(0.0, 0.0003),
        com=0.22,
        texture=0.02,
        stripes=0.2,
    ),
    "cylinder": dict(
        shape="disk",
        length=(0.05, 0.11),
        width=(0.05, 0.11),
        height=(0.06, 0.18),
        mass=(0.1, 0.8),
        porosity=(0.0, 0.03),
        fragility=(0.0, 0.3),
        compliance=(0.0, 0.1),
        roughness=(0.0, 0.0005),
        com=0.1,
        texture=0.02,
        stripes=0.25,
    ),
    "book": dict(
        shape="box",
        length=(0.15, 0.27),
        width=(0.10, 0.19),
        height=(0.015, 0.05),
        density=(550, 900),
        porosity=(0.0, 0.08),
        fragility=(0.0, 0.05),
        compliance=(0.0, 0.1),
        roughness=(0.0002, 0.0008),
        com=0.05,
        texture=0.03,
        stripes=0.3,
    ),
    "plush": dict(
        shape="ellipse",
        length=(0.12, 0.28),
        width=(0.10, 0.2),
        height=(0.05, 0.11),
        mass=(0.08, 0.45),
        porosity=(0.3, 0.7),
        fragility=(0.0, 0.05),
        compliance=(0.85, 1.0),
        roughness=(0.003, 0.007),
        com=0.1,
        texture=0.25,
        stripes=0.0,
    ),
    "transparent": dict(
        shape="box",
        length=(0.08, 0.2),
        width=(0.06, 0.15),
        height=(0.04, 0.12),
        mass=(0.08, 0.6),
        porosity=(0.0, 0.02),
        fragility=(0.1, 0.45),
        compliance=(0.0, 0.2),
        roughness=(0.0003, 0.0012),
        com=0.12,
        texture=0.0,
        stripes=0.0,
    ),
    "irregular": dict(
        shape="blob",
        length=(0.08, 0.24),
        width=(0.07, 0.18),
        height=(0.03, 0.11),
        mass=(0.1, 1.1),
        porosity=(0.0, 0.25),
        fragility=(0.0, 0.4),
        compliance=(0.1, 0.5),
        roughness=(0.001, 0.004),
        com=0.3,
        texture=0.12,
        stripes=0.0,
    ),
}

# Parcels: bigger, heavier, looser film, padded mailers; a harder mix than retail items.
_PACKAGE_TWEAKS: dict[str, dict[str, Any]] = {
    "box": dict(
        length=(0.12, 0.32),
        width=(0.10, 0.24),
        height=(0.06, 0.2),
        density=(150, 600),
        com=0.35,
        fragility=(0.0, 0.45),
        roughness=(0.0005, 0.002),
    ),
    "envelope": dict(
        height=(0.01, 0.05),
        mass=(0.1, 1.2),
        roughness=(0.002, 0.006),
        porosity=(0.1, 0.45),
        compliance=(0.3, 0.6),
    ),
    "poly_bag": dict(
        mass=(0.2, 2.5),
        roughness=(0.004, 0.01),
        height=(0.04, 0.12),
        compliance=(0.4, 0.8),
        fragility=(0.05, 0.3),
        com=0.25,
    ),
}

_PALETTES: dict[str, list[tuple[float, float, float]]] = {
    "box": [(0.62, 0.46, 0.30), (0.70, 0.55, 0.38), (0.55, 0.40, 0.26), (0.85, 0.85, 0.82), (0.2, 0.35, 0.6)],
    "envelope": [(0.92, 0.91, 0.88), (0.85, 0.75, 0.55), (0.95, 0.95, 0.95), (0.75, 0.6, 0.8)],
    "book": [(0.6, 0.1, 0.1), (0.1, 0.2, 0.5), (0.15, 0.45, 0.2), (0.8, 0.7, 0.2), (0.06, 0.06, 0.07)],
    "transparent": [(0.85, 0.9, 0.95)],
}


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


class Catalogue:
    """Draws items of a class mix with hidden properties; one generator per cell keeps runs reproducible."""

    def __init__(self, mix: dict[str, float], *, variant: str, rng: np.random.Generator) -> None:
        names = [n for n, w in mix.items() if w > 0]
        weights = np.array([mix[n] for n in names], dtype=np.float64)
        self._names = names
        self._p = weights / weights.sum()
        self._variant = variant
        self._rng = rng
        self._next_uid = 1

    def draw(self) -> Item:
        rng = self._rng
        name = self._names[int(rng.choice(len(self._names), p=self._p))]
        spec = dict(_CLASS_SPECS[name])
        if self._variant == "packages":
            spec.update(_PACKAGE_TWEAKS.get(name, {}))
        length = _uniform(rng, spec["length"])
        width = min(_uniform(rng, spec["width"]), length)
        shape = spec["shape"]
        if name == "cylinder" and rng.random() < 0.5:  # half the cans and tubes lie on their side
            shape, length, width = "cylinder_lying", _uniform(rng, (0.1, 0.24)), _uniform(rng, (0.04, 0.09))
        if shape == "disk":
            width = length
        height = width if shape == "cylinder_lying" else _uniform(rng, spec["height"])
        if "density" in spec:
            mass = length * width * height * _uniform(rng, spec["density"])
        else:
            mass = _uniform(rng, spec["mass"])
        com = spec["com"]
        com_offset = (float(rng.uniform(-com, com) * length / 2), float(rng.uniform(-com, com) * width / 2))
        if name in _PALETTES and rng.random() < 0.8:
            palette = _PALETTES[name]
            base = np.array(palette[int(rng.integers(len(palette)))])
            colour = np.clip(base + rng.normal(0, 0.04, 3), 0.02, 1.0)
        else:
            colour = rng.uniform(0.03, 0.95, 3) ** 1.3
        uid = self._next_uid
        self._next_uid += 1
        return Item(
            uid=uid,
            semantic_class=CLASS_INDEX[name],
            shape=shape,
            length_m=length,
            width_m=width,
            height_m=height,
            mass_kg=max(mass, 0.02),
            com_offset_m=com_offset,
            porosity=_uniform(rng, spec["porosity"]),
            fragility=_uniform(rng, spec["fragility"]),
            compliance=_uniform(rng, spec["compliance"]),
            roughness_m=_uniform(rng, spec["roughness"]),
            colour=(float(colour[0]), float(colour[1]), float(colour[2])),
            texture=spec["texture"],
            stripes=spec["stripes"] * float(rng.random() < 0.7),
            transparent=name == "transparent",
            seed=int(rng.integers(2**31)),
        )
