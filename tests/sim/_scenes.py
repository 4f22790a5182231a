"""Hand-built totes for the physics tests: items with chosen poses and hidden properties."""

from __future__ import annotations

import numpy as np

from pickeval.schemas.classes import CLASS_INDEX
from pickeval.sim.catalogue import Item
from pickeval.sim.config import CellConfig
from pickeval.sim.physics import GripperPose, PickPhysics, evaluate_pick
from pickeval.sim.tote import Tote, ToteGeometry, ToteRender

CONFIG = CellConfig()
MPP = CONFIG.camera.metres_per_pixel
ALL_CUPS = np.arange(len(CONFIG.gripper.cups))


def item(
    uid: int,
    *,
    u: float,
    v: float,
    theta: float = 0.0,
    cls: str = "box",
    shape: str = "box",
    length: float = 0.2,
    width: float = 0.12,
    height: float = 0.06,
    mass: float = 0.5,
    porosity: float = 0.0,
    wrap: float = 0.0,
    compliance: float = 0.1,
    roughness: float = 0.0,
    com: tuple[float, float] = (0.0, 0.0),
    fragility: float = 0.0,
) -> Item:
    return Item(
        uid=uid,
        semantic_class=CLASS_INDEX[cls],
        shape=shape,
        length_m=length,
        width_m=width,
        height_m=height,
        mass_kg=mass,
        com_offset_m=com,
        porosity=porosity,
        wrap=wrap,
        fragility=fragility,
        compliance=compliance,
        roughness_m=roughness,
        transparent=False,
        seed=uid,
        u=u,
        v=v,
        theta=theta,
    )


def tote(*items: Item) -> tuple[ToteRender, dict[int, Item]]:
    t = Tote(ToteGeometry.from_config(CONFIG.tote, CONFIG.camera), CONFIG.camera)
    t.items.extend(items)
    return t.render(), t.items_by_uid()


def pick(
    truth: ToteRender,
    items: dict[int, Item],
    target: int,
    *,
    u: float,
    v: float,
    rotation: float = 0.0,
    cups: np.ndarray = ALL_CUPS,
) -> PickPhysics:
    return evaluate_pick(
        truth,
        items,
        target,
        GripperPose(pixel_u=u, pixel_v=v, wrist_rotation=rotation, approach=(0.0, 0.0, 1.0), active=cups),
        camera=CONFIG.camera,
        gripper=CONFIG.gripper,
        rng=None,
    )
