"""Items of the synthetic cell: 9 semantic classes, their shapes and their hidden physical properties.

Every item has a visible side (footprint, top surface, its `Look`) and a hidden side (mass, centre of
mass, porosity, wrap, fragility, compliance, fill) that the images only hint at. Classes hold material
families (paper or film mailers, film or mesh bags, glass or plastic bottles, boxes of fragile goods,
shrink-wrapped packs), and the look of each item is drawn from its own hidden properties with noise
(:mod:`pickeval.sim.looks`), painted in the item's frame so it moves with the item:

- porosity: weave amplitude and period, fibre fuzz (paper, fabric, mesh leak vacuum);
- wrap (loose film): gloss and gloss streaks, whose folds also lose depth; the same folds leak under a cup;
- mass: the size and class, and in containers the tint of their contents (``fill``); transparent walls
  above the contents lose depth, the contents return it;
- centre of mass: visible geometry (a bottle's contents sit away from its cap; an irregular item's
  larger lobes are heavier) plus a hidden remainder;
- compliance: fine shading wrinkles (below the depth sensor's resolution) and a flatter, sagging profile;
- fragility: a glass look (bottles), a printed handling mark (mostly, not only, on fragile goods).

How well each hint follows its property, over 20,000 retail items (Pearson and Spearman correlation of
the look parameter with the property; the rendered pixels add occlusion, lighting and sensor noise):

| hint ~ property | items | Pearson | Spearman |
|---|---|---|---|
| weave amplitude ~ porosity | 20000 | 0.91 | 0.96 |
| weave period ~ porosity | 20000 | 0.86 | 0.49 |
| fuzz ~ porosity | 20000 | 0.92 | 0.85 |
| fuzz ~ porosity, within plush | 1145 | 0.55 | 0.59 |
| gloss ~ wrap | 20000 | 0.56 | 0.53 |
| gloss streaks ~ wrap | 20000 | 0.89 | 0.99 |
| gloss streaks ~ wrap, within poly bags | 3288 | 0.76 | 0.87 |
| wrinkles ~ compliance | 20000 | 0.86 | 0.93 |
| tint ~ fill, containers | 3034 | 0.88 | 0.88 |
| tint ~ log mass, containers | 3034 | 0.47 | 0.47 |
| nominal mass (class, size) ~ mass, log | 20000 | 0.66 | 0.66 |
| glass look ~ fragility, bottles | 1651 | 0.96 | 0.80 |
| handling mark ~ fragility, marked classes | 9604 | 0.51 | 0.41 |
| cap side x tint ~ centre of mass along the axis, bottles | 1651 | 0.92 | 0.92 |
| heavier lobe ~ centre of mass along the axis, irregular | 1673 | 0.76 | 0.74 |

What the rendered pixels keep of these hints is measured by ``bench/information_audit.py``: within
classes, a ridge probe on the camera's own pixels of the target explains 0.35 of the variance of
porosity and 0.22 of wrap, one on the 96-px local crop 0.04 of each (its window shrinks 2.5-fold,
which averages fine texture away).

No expert feature of feature set 1 reads the colour image, so the RGB hints are new to the features;
the depth hints (holes on wrap folds and empty transparent walls, sagging profiles) change what the
depth features measure only through the new pixels. Sizes are at the tote floor (metres); shapes are
rasterised on the image grid at ``metres_per_pixel``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from pickeval.schemas.classes import CLASS_INDEX, SEMANTIC_CLASSES
from pickeval.sim.looks import Look, draw_look, surface_maps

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
    transparent: bool
    seed: int
    wrap: float = 0.0  # 0 none .. 1 loose film overwrap (folds leak under a cup)
    fill: float = 0.0  # share of a container's volume holding its contents (0 for other items)
    nominal_mass_kg: float = 0.0  # the mass class and size suggest (0: same as mass_kg)
    look: Look = field(default_factory=Look)
    lobes: tuple[tuple[float, float, float, float], ...] = ()  # blobs: (centre a, b, half-axes) / half size
    u: float = 0.0
    v: float = 0.0
    theta: float = 0.0
    _cache: dict[tuple[float, float], Raster] = field(default_factory=dict, repr=False)

    @property
    def class_name(self) -> str:
        return SEMANTIC_CLASSES[self.semantic_class]

    @property
    def dark(self) -> bool:
        return self.look.dark

    def raster(self, metres_per_pixel: float) -> Raster:
        """Footprint mask, top-surface profile (m above the item's base) and the look's surface maps
        (albedo, gloss, depth-dropout weight), in a window centred on the item."""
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


@dataclass(frozen=True)
class Raster:
    """An item drawn on a square window of pixels centred on its pose."""

    mask: np.ndarray  # bool footprint
    profile: np.ndarray  # float32, m above the item's base
    albedo: np.ndarray  # float32 multiplier of the item's colour
    gloss: np.ndarray  # float32 specular strength
    dropout: np.ndarray  # float32 in [0, 1]: weight of the depth the sensor loses here


def _smooth_noise(shape: tuple[int, int], cells: int, rng: np.random.Generator) -> np.ndarray:
    """Band-limited noise in [-1, 1]: a coarse random grid upsampled with cubic interpolation."""
    coarse = rng.uniform(-1, 1, size=(max(2, cells), max(2, cells))).astype(np.float32)
    return cv2.resize(coarse, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC).clip(-1, 1)


def _blob_lobes(rng: np.random.Generator) -> tuple[tuple[float, float, float, float], ...]:
    """Three ellipses whose union is an irregular item, as shares of its half length and half width."""
    return tuple(
        (
            float(rng.uniform(-0.4, 0.4)),
            float(rng.uniform(-0.4, 0.4)),
            float(rng.uniform(0.45, 0.65)),
            float(rng.uniform(0.45, 0.7)),
        )
        for _ in range(3)
    )


def _rasterise(item: Item, mpp: float) -> Raster:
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
    # Soft items sag: their profile flattens into a plateau the more compliant they are.
    sag = 0.6 - 0.3 * item.compliance
    if item.shape == "box":
        mask = (np.abs(a) <= half_l) & (np.abs(b) <= half_w)
        edge = np.minimum(half_l - np.abs(a), half_w - np.abs(b))
        profile = h - np.clip(2.0 - edge, 0, 2.0) * 0.002  # a 2-pixel bevel
    elif item.shape == "ellipse":
        r2 = (a / half_l) ** 2 + (b / half_w) ** 2
        mask = r2 <= 1.0
        profile = h * np.sqrt(np.clip(1.0 - r2, 0, 1)) ** sag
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
    else:  # blob: the union of three ellipses
        lobes = item.lobes or _blob_lobes(rng)
        mask = np.zeros(uu.shape, dtype=bool)
        dome = np.zeros(uu.shape, dtype=np.float32)
        for oa, ob, sa, sb in lobes:
            r2 = ((a - oa * half_l) / (sa * half_l)) ** 2 + ((b - ob * half_w) / (sb * half_w)) ** 2
            mask |= r2 <= 1.0
            dome = np.maximum(dome, np.sqrt(np.clip(1.0 - r2, 0, 1)) ** (sag / 0.6))
        profile = h * (0.35 + 0.65 * dome)
    profile = profile + item.roughness_m * bumps
    profile = np.where(mask, np.clip(profile, 0.002, None), 0.0).astype(np.float32)
    albedo, gloss, dropout = surface_maps(item.look, a, b, half_l, item.seed)
    return Raster(mask=mask, profile=profile, albedo=albedo, gloss=gloss, dropout=dropout)


# Per class: shape, size ranges (m), density or mass range, hidden property ranges, look.
# Values are plausible for retail items; the "packages" variant scales some of them (see _PACKAGE_TWEAKS).
# ``materials`` lists (share, overrides) of material families within a class: paper against film mailers,
# film against mesh bags, glass against plastic bottles, goods with fragile contents.
_CLASS_SPECS: dict[str, dict[str, Any]] = {
    "box": dict(
        shape="box",
        length=(0.08, 0.26),
        width=(0.06, 0.18),
        height=(0.04, 0.14),
        density=(60, 450),
        porosity=(0.0, 0.05),
        fragility=(0.0, 0.2),
        compliance=(0.05, 0.15),
        roughness=(0.0003, 0.001),
        com=0.22,
        stripes=0.35,
        materials=[
            (0.2, dict(fragility=(0.4, 0.9))),  # glassware, electronics
            (0.12, dict(wrap=(0.15, 0.6))),  # shrink-wrapped multipacks
        ],
    ),
    "envelope": dict(
        shape="box",
        length=(0.15, 0.32),
        width=(0.11, 0.23),
        height=(0.004, 0.016),
        mass=(0.04, 0.45),
        porosity=(0.0, 0.03),
        fragility=(0.0, 0.05),
        compliance=(0.5, 0.8),
        roughness=(0.0005, 0.002),
        com=0.15,
        stripes=0.1,
        materials=[
            (0.55, dict(porosity=(0.1, 0.4))),  # paper and padded mailers
            (0.45, dict(wrap=(0.2, 0.7))),  # film mailers
        ],
    ),
    "poly_bag": dict(
        shape="ellipse",
        length=(0.14, 0.32),
        width=(0.10, 0.22),
        height=(0.025, 0.08),
        mass=(0.08, 1.2),
        porosity=(0.0, 0.03),
        fragility=(0.02, 0.15),
        compliance=(0.7, 0.95),
        roughness=(0.0015, 0.004),
        com=0.25,
        stripes=0.0,
        wrap=(0.1, 0.9),
        materials=[(0.15, dict(porosity=(0.35, 0.8), wrap=(0.0, 0.0)))],  # mesh bags
    ),
    "bottle": dict(
        shape="cylinder_lying",
        length=(0.15, 0.28),
        width=(0.055, 0.09),
        height=(0.0, 0.0),
        liquid=950.0,
        container=0.12,  # kg of plastic per litre of volume
        porosity=(0.0, 0.0),
        fragility=(0.02, 0.2),
        compliance=(0.0, 0.1),
        roughness=(0.0, 0.0003),
        com=0.1,
        stripes=0.2,
        materials=[(0.3, dict(fragility=(0.5, 0.9), container=0.6, glass=True))],
    ),
    "cylinder": dict(
        shape="disk",
        length=(0.05, 0.11),
        width=(0.05, 0.11),
        height=(0.06, 0.18),
        mass=(0.1, 0.9),
        porosity=(0.0, 0.03),
        fragility=(0.0, 0.3),
        compliance=(0.0, 0.1),
        roughness=(0.0, 0.0005),
        com=0.2,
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
        com=0.1,
        stripes=0.3,
        materials=[(0.1, dict(wrap=(0.1, 0.4)))],  # shrink-wrapped sets
    ),
    "plush": dict(
        shape="ellipse",
        length=(0.12, 0.28),
        width=(0.10, 0.2),
        height=(0.05, 0.11),
        mass=(0.08, 0.45),
        porosity=(0.3, 0.75),
        fragility=(0.0, 0.05),
        compliance=(0.85, 1.0),
        roughness=(0.003, 0.007),
        com=0.15,
        stripes=0.0,
    ),
    "transparent": dict(
        shape="box",
        length=(0.08, 0.2),
        width=(0.06, 0.15),
        height=(0.04, 0.12),
        liquid=950.0,
        container=0.15,
        porosity=(0.0, 0.02),
        fragility=(0.1, 0.6),
        compliance=(0.0, 0.2),
        roughness=(0.0003, 0.0012),
        com=0.25,
        stripes=0.0,
        materials=[(0.5, dict(liquid=250.0))],  # dry goods behind the wall
    ),
    "irregular": dict(
        shape="blob",
        length=(0.08, 0.24),
        width=(0.07, 0.18),
        height=(0.03, 0.11),
        mass=(0.1, 1.3),
        porosity=(0.0, 0.05),
        fragility=(0.0, 0.5),
        compliance=(0.1, 0.5),
        roughness=(0.001, 0.004),
        com=0.2,
        stripes=0.0,
        materials=[
            (0.3, dict(porosity=(0.15, 0.5))),  # foam, fabric
            (0.3, dict(wrap=(0.1, 0.6))),  # loosely bagged parts
        ],
    ),
}

# Parcels: bigger, heavier, looser film, padded mailers; a harder mix than retail items.
_PACKAGE_TWEAKS: dict[str, dict[str, Any]] = {
    "box": dict(
        length=(0.12, 0.32),
        width=(0.10, 0.24),
        height=(0.06, 0.2),
        density=(100, 600),
        com=0.4,
        roughness=(0.0005, 0.002),
    ),
    "envelope": dict(
        height=(0.01, 0.05),
        mass=(0.1, 1.2),
        roughness=(0.002, 0.006),
        compliance=(0.3, 0.6),
        materials=[(0.6, dict(porosity=(0.15, 0.5))), (0.4, dict(wrap=(0.3, 0.8)))],
    ),
    "poly_bag": dict(
        mass=(0.2, 2.5),
        roughness=(0.004, 0.01),
        height=(0.04, 0.12),
        compliance=(0.4, 0.8),
        fragility=(0.05, 0.3),
        wrap=(0.3, 1.0),
        com=0.3,
        materials=[],
    ),
}

_PALETTES: dict[str, list[tuple[float, float, float]]] = {
    "box": [(0.62, 0.46, 0.30), (0.70, 0.55, 0.38), (0.55, 0.40, 0.26), (0.85, 0.85, 0.82), (0.2, 0.35, 0.6)],
    "envelope": [(0.92, 0.91, 0.88), (0.85, 0.75, 0.55), (0.95, 0.95, 0.95), (0.75, 0.6, 0.8)],
    "book": [(0.6, 0.1, 0.1), (0.1, 0.2, 0.5), (0.15, 0.45, 0.2), (0.8, 0.7, 0.2), (0.06, 0.06, 0.07)],
    "transparent": [(0.85, 0.9, 0.95)],
}
_GLASS_COLOURS = [(0.55, 0.75, 0.5), (0.6, 0.45, 0.25), (0.85, 0.9, 0.9)]


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _median(bounds: tuple[float, float]) -> float:
    return (bounds[0] + bounds[1]) / 2


def _material(spec: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """The class's spec with the overrides of one material family drawn by its share."""
    draw = rng.random()
    for share, overrides in spec.get("materials", []):
        if draw < share:
            return {**spec, **overrides}
        draw -= share
    return spec


def _com_offset(
    spec: dict[str, Any],
    rng: np.random.Generator,
    *,
    length: float,
    width: float,
    cap_end: int,
    fill: float,
    lobes: tuple[tuple[float, float, float, float], ...],
) -> tuple[float, float]:
    """Centre of mass: what the visible geometry implies, plus a hidden remainder."""
    half_l, half_w = length / 2, width / 2
    seen_a = seen_b = 0.0
    if cap_end:  # a bottle's contents sit in its body, away from the cap and the neck
        seen_a = -cap_end * 0.3 * half_l * fill
    elif lobes:  # the larger (thicker) lobes of an irregular item carry more of its mass
        weights = np.array([(sa * sb) ** 1.5 for _, _, sa, sb in lobes])
        seen_a = float(np.dot(weights, [la for la, _, _, _ in lobes]) / weights.sum()) * half_l
        seen_b = float(np.dot(weights, [lb for _, lb, _, _ in lobes]) / weights.sum()) * half_w
    com = spec["com"]
    return (
        seen_a + float(rng.uniform(-com, com) * half_l),
        seen_b + float(rng.uniform(-com, com) * half_w),
    )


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
        spec = _material(spec, rng)
        length = _uniform(rng, spec["length"])
        width = min(_uniform(rng, spec["width"]), length)
        shape = spec["shape"]
        if name == "cylinder" and rng.random() < 0.5:  # half the cans and tubes lie on their side
            shape, length, width = "cylinder_lying", _uniform(rng, (0.1, 0.24)), _uniform(rng, (0.04, 0.09))
        if shape == "disk":
            width = length
        height = width if shape == "cylinder_lying" else _uniform(rng, spec["height"])
        fill = 0.0
        if "liquid" in spec:  # a container: its wall, and contents filling a share of it
            volume = length * width * height * (0.62 if shape == "cylinder_lying" else 0.85)
            fill = _uniform(rng, (0.05, 1.0))
            wall = spec["container"] * volume * 1000
            mass = wall + fill * volume * spec["liquid"]
            nominal = wall + 0.5 * volume * 600
        elif "density" in spec:
            mass = length * width * height * _uniform(rng, spec["density"])
            nominal = length * width * height * _median(spec["density"])
        else:
            mass = _uniform(rng, spec["mass"])
            nominal = _median(spec["mass"])
        glass = bool(spec.get("glass", False))
        if glass:
            colour = np.array(_GLASS_COLOURS[int(rng.integers(len(_GLASS_COLOURS)))])
        elif name in _PALETTES and rng.random() < 0.8:
            palette = _PALETTES[name]
            base = np.array(palette[int(rng.integers(len(palette)))])
            colour = np.clip(base + rng.normal(0, 0.04, 3), 0.02, 1.0)
        else:
            colour = rng.uniform(0.03, 0.95, 3) ** 1.3
        porosity = _uniform(rng, spec["porosity"])
        fragility = _uniform(rng, spec["fragility"])
        compliance = _uniform(rng, spec["compliance"])
        wrap = _uniform(rng, spec.get("wrap", (0.0, 0.0)))
        look = draw_look(
            rng,
            class_name=name,
            colour=(float(colour[0]), float(colour[1]), float(colour[2])),
            stripes=spec["stripes"] * float(rng.random() < 0.7),
            porosity=porosity,
            wrap=wrap,
            compliance=compliance,
            fragility=fragility,
            fill=fill,
            glass=glass,
        )
        lobes = _blob_lobes(rng) if shape == "blob" else ()
        com_offset = _com_offset(
            spec, rng, length=length, width=width, cap_end=look.cap_end, fill=fill, lobes=lobes
        )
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
            porosity=porosity,
            fragility=fragility,
            compliance=compliance,
            roughness_m=_uniform(rng, spec["roughness"]),
            transparent=name == "transparent",
            seed=int(rng.integers(2**31)),
            wrap=wrap,
            fill=fill,
            nominal_mass_kg=max(nominal, 0.02),
            look=look,
            lobes=lobes,
        )
