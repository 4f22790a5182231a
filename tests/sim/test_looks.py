"""Looks of items: attached to the item, drawn per item from its hidden properties, never per class."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pickeval.metrics.ranking import midranks
from pickeval.sim.catalogue import Catalogue, Item
from pickeval.sim.config import CatalogueConfig, NoiseConfig
from pickeval.sim.looks import Look
from pickeval.sim.sensors import render_rgb

from ._scenes import CONFIG, MPP, item, tote

CX, CY = CONFIG.camera.cx, CONFIG.camera.cy
TEXTURED = Look(colour=(0.6, 0.5, 0.4), weave=0.2, weave_period_px=5.0, fuzz=0.1, wrinkles=0.1, streaks=0.8)


def spearmanr(x: object, y: object) -> tuple[float]:
    """Spearman's rank correlation (ties get mid-ranks), shaped like scipy's result."""
    rx, ry = midranks(np.asarray(x, dtype=np.float64)), midranks(np.asarray(y, dtype=np.float64))
    return (float(np.corrcoef(rx, ry)[0, 1]),)


def _draw(n: int, *, seed: int = 0) -> list[Item]:
    catalogue = Catalogue(CatalogueConfig().mix, variant="retail", rng=np.random.default_rng(seed))
    return [catalogue.draw() for _ in range(n)]


def test_the_texture_moves_with_the_item() -> None:
    # Without sensor noise, the item's pixels at a shifted pose are its pixels at the first pose, shifted.
    quiet = NoiseConfig(rgb_sigma=0.0)
    rng = np.random.default_rng(0)
    here = item(1, u=CX - 40, v=CY - 10, length=0.12, width=0.08)
    there = item(1, u=CX + 60, v=CY + 30, length=0.12, width=0.08)
    here.look = there.look = TEXTURED
    images = []
    for placed in (here, there):
        truth, items = tote(placed)
        images.append(render_rgb(truth, list(items.values()), CONFIG.camera, quiet, rng).astype(int))
    half = int(0.05 / MPP)
    a = images[0][int(CY - 10) - half : int(CY - 10) + half, int(CX - 40) - half : int(CX - 40) + half]
    b = images[1][int(CY + 30) - half : int(CY + 30) + half, int(CX + 60) - half : int(CX + 60) + half]
    assert a.std() > 5  # there is a texture to compare
    assert np.abs(a - b).max() <= 1


def test_the_texture_turns_with_the_item() -> None:
    flat = item(1, u=CX, v=CY, length=0.12, width=0.12, theta=0.0)
    flat.look = TEXTURED
    turned = replace(flat, theta=np.pi / 2, _cache={})
    albedo = flat.raster(MPP).albedo
    # Turning the item by a quarter turns its item-frame pattern on the image grid by a quarter.
    close = np.isclose(np.rot90(albedo, k=-1), turned.raster(MPP).albedo, atol=1e-3)
    assert close.mean() > 0.98


def test_looks_follow_the_hidden_properties_of_each_item_not_its_class() -> None:
    items = _draw(3000)
    porous = [it for it in items if it.class_name == "envelope"]
    weave = np.array([it.look.weave for it in porous])
    assert weave.std() > 0.01  # not a class constant
    assert spearmanr(weave, [it.porosity for it in porous])[0] > 0.6
    bags = [it for it in items if it.class_name == "poly_bag" and it.wrap > 0]
    assert spearmanr([it.look.streaks for it in bags], [it.wrap for it in bags])[0] > 0.6
    containers = [it for it in items if it.class_name in ("bottle", "transparent")]
    assert spearmanr([it.look.tint for it in containers], [it.fill for it in containers])[0] > 0.6
    # Informative, never a lookup: equal hints come with unequal properties.
    assert spearmanr(weave, [it.porosity for it in porous])[0] < 0.999


def test_drawn_items_have_physical_hidden_properties() -> None:
    for it in _draw(2000, seed=1):
        assert 0.0 <= it.porosity <= 1.0 and 0.0 <= it.wrap <= 1.0 and 0.0 <= it.fragility <= 1.0
        assert 0.0 <= it.compliance <= 1.0 and it.mass_kg >= 0.02 and it.nominal_mass_kg > 0
        assert (0.05 <= it.fill <= 1.0) == (it.class_name in ("bottle", "transparent"))
        half = max(it.length_m, it.width_m) / 2
        assert np.hypot(*it.com_offset_m) < half  # the centre of mass lies under the item
