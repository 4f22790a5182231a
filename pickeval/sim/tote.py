"""The tote: items dropped one after another onto a height map, so later items occlude earlier ones.

The tote is rebuilt for every scene from its items in drop order. Removing an item therefore lets the
items that rested on it settle, and a dropped item lands on top of the pile. Heights are metres above the
tote floor on the image grid (weak perspective at the floor distance). A rigid item rests on the highest
point under its footprint; a compliant one sinks in, resting at a lower percentile of the support.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pickeval.sim.catalogue import Item
    from pickeval.sim.config import CameraConfig, ToteConfig

OUTSIDE_HEIGHT_M = -0.03  # the conveyor the tote stands on


def _rest_percentile(item: Item) -> float:
    # A rigid item tilts over the highest points below it (small overlaps are hidden in the tilt);
    # a compliant one drapes over what is below it.
    return 88.0 - 35.0 * item.compliance


def _order_statistic(values: np.ndarray, percent: float) -> float:
    """The nearest-rank percentile: a partial sort, cheaper than interpolating ``np.percentile``."""
    k = round(percent / 100.0 * (values.size - 1))
    return float(np.partition(values, k)[k])


@dataclass
class ToteGeometry:
    """Pixel extents of the tote's inner floor and its wall."""

    u0: int
    u1: int
    v0: int
    v1: int
    wall_px: int
    wall_height_m: float

    @classmethod
    def from_config(cls, tote: ToteConfig, camera: CameraConfig) -> ToteGeometry:
        mpp = camera.metres_per_pixel
        half_u = tote.length_m / mpp / 2
        half_v = tote.width_m / mpp / 2
        return cls(
            u0=round(camera.cx - half_u),
            u1=round(camera.cx + half_u),
            v0=round(camera.cy - half_v),
            v1=round(camera.cy + half_v),
            wall_px=max(2, round(tote.wall_thickness_m / mpp)),
            wall_height_m=tote.wall_height_m,
        )

    def inside(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return (u >= self.u0) & (u < self.u1) & (v >= self.v0) & (v < self.v1)


@dataclass
class ToteRender:
    """The true state of one scene."""

    height: np.ndarray  # HxW float32, m above the tote floor
    top_uid: np.ndarray  # HxW int32, uid of the item seen from above; 0 floor, -1 tote wall or outside
    albedo: np.ndarray  # HxW float32, colour multiplier of the item seen from above (print, weave, tint)
    gloss: np.ndarray  # HxW float32, its specular strength
    dropout: np.ndarray  # HxW float32 in [0, 1], weight of the depth the sensor loses there
    base: dict[int, float]  # uid -> height of the item's base
    support: dict[int, dict[int, float]]  # uid -> {uid below: share of its footprint resting on it}
    footprint_px: dict[int, int]  # uid -> footprint area in pixels


@dataclass
class Tote:
    """Items in drop order, and the geometry they lie in."""

    geometry: ToteGeometry
    camera: CameraConfig
    items: list[Item] = field(default_factory=list)
    _canvas: ToteRender | None = field(default=None, repr=False)

    def place_randomly(self, item: Item, rng: np.random.Generator, *, keep_rotation: bool = False) -> None:
        """Give ``item`` a random pose whose footprint lies inside the tote floor."""
        mpp = self.camera.metres_per_pixel
        if not keep_rotation:
            item.theta = float(rng.uniform(0, np.pi))
        c, s = abs(np.cos(item.theta)), abs(np.sin(item.theta))
        half_u = (c * item.length_m + s * item.width_m) / 2 / mpp
        half_v = (s * item.length_m + c * item.width_m) / 2 / mpp
        g = self.geometry
        lo_u, hi_u = g.u0 + half_u + 1, g.u1 - half_u - 1
        lo_v, hi_v = g.v0 + half_v + 1, g.v1 - half_v - 1
        item.u = float(rng.uniform(lo_u, hi_u)) if hi_u > lo_u else (g.u0 + g.u1) / 2
        item.v = float(rng.uniform(lo_v, hi_v)) if hi_v > lo_v else (g.v0 + g.v1) / 2

    def drop(self, item: Item, rng: np.random.Generator, *, tries: int = 6) -> None:
        """Drop ``item`` into the tote. Items slide into hollows: of a few random poses the lowest wins."""
        canvas = self.render()
        best: tuple[float, float, float] | None = None
        best_rest = np.inf
        # One rotation, several positions: the item's raster is computed once.
        for attempt in range(tries):
            self.place_randomly(item, rng, keep_rotation=attempt > 0)
            rest = self._rest_height(item, canvas.height)
            if rest < best_rest:
                best_rest, best = rest, (item.u, item.v, item.theta)
        if best is not None:
            item.u, item.v, item.theta = best
        self.items.append(item)
        self._paint(item, canvas)  # a dropped item lands on top: the cached state stays exact

    def _rest_height(self, item: Item, height: np.ndarray) -> float:
        mask = item.raster(self.camera.metres_per_pixel).mask
        r = mask.shape[0] // 2
        cu, cv = round(item.u), round(item.v)
        region = height[cv - r : cv + r + 1, cu - r : cu + r + 1]
        if region.shape != mask.shape:
            return np.inf
        return _order_statistic(region[mask], _rest_percentile(item))

    def remove(self, uids: set[int]) -> list[Item]:
        """Take items out; those that rested on them settle when the tote is next rendered."""
        removed = [it for it in self.items if it.uid in uids]
        self.items = [it for it in self.items if it.uid not in uids]
        self._canvas = None
        return removed

    def clear(self) -> None:
        self.items = []
        self._canvas = None

    def nudge(self, uid: int, du: float, dv: float) -> None:
        for item in self.items:
            if item.uid == uid:
                item.u += du
                item.v += dv
        self._canvas = None

    def render(self) -> ToteRender:
        """The true state: cached while items are only added, rebuilt in drop order after any removal."""
        if self._canvas is None:
            canvas = self._empty()
            for item in self.items:
                self._paint(item, canvas)
            self._canvas = canvas
        return self._canvas

    def _empty(self) -> ToteRender:
        cam = self.camera
        g = self.geometry
        height = np.full((cam.height, cam.width), OUTSIDE_HEIGHT_M, dtype=np.float32)
        top = np.full((cam.height, cam.width), -1, dtype=np.int32)
        w = g.wall_px
        height[g.v0 - w : g.v1 + w, g.u0 - w : g.u1 + w] = g.wall_height_m
        height[g.v0 : g.v1, g.u0 : g.u1] = 0.0
        top[g.v0 : g.v1, g.u0 : g.u1] = 0
        return ToteRender(
            height=height,
            top_uid=top,
            albedo=np.ones((cam.height, cam.width), dtype=np.float32),
            gloss=np.zeros((cam.height, cam.width), dtype=np.float32),
            dropout=np.zeros((cam.height, cam.width), dtype=np.float32),
            base={},
            support={},
            footprint_px={},
        )

    def _paint(self, item: Item, canvas: ToteRender) -> None:
        """Let ``item`` come to rest on ``canvas`` and draw it there."""
        cam = self.camera
        raster = item.raster(cam.metres_per_pixel)
        mask, profile = raster.mask, raster.profile
        r = mask.shape[0] // 2
        cu, cv = round(item.u), round(item.v)
        # Clip the window to the image; items are placed inside the tote so this rarely cuts.
        a0, b0 = max(cv - r, 0), max(cu - r, 0)
        a1, b1 = min(cv + r + 1, cam.height), min(cu + r + 1, cam.width)
        m = mask[a0 - (cv - r) : a1 - (cv - r), b0 - (cu - r) : b1 - (cu - r)]
        window = (slice(a0 - (cv - r), a1 - (cv - r)), slice(b0 - (cu - r), b1 - (cu - r)))
        p = profile[window]
        region = canvas.height[a0:a1, b0:b1]
        region_top = canvas.top_uid[a0:a1, b0:b1]
        under = region[m]
        if under.size == 0:
            return
        # Compliant items drape over what is below them instead of resting on its highest point.
        rest = max(_order_statistic(under, _rest_percentile(item)), 0.0)
        touching = m & (region >= rest - 0.008)
        ids, counts = np.unique(region_top[touching], return_counts=True)
        total = max(int(counts.sum()), 1)
        canvas.support[item.uid] = {int(i): c / total for i, c in zip(ids, counts, strict=True) if i > 0}
        new_top = rest + p
        upd = m & (new_top > region)
        region[upd] = new_top[upd]
        region_top[upd] = item.uid
        # The look is painted with the item, in its own frame: it moves with the item.
        for painted, own in (
            (canvas.albedo, raster.albedo),
            (canvas.gloss, raster.gloss),
            (canvas.dropout, raster.dropout),
        ):
            painted[a0:a1, b0:b1][upd] = own[window][upd]
        canvas.base[item.uid] = rest
        canvas.footprint_px[item.uid] = int(m.sum())

    def items_by_uid(self) -> dict[int, Item]:
        return {it.uid: it for it in self.items}
