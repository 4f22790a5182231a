"""Hand-built pick scenes with known geometry, written as a small lake of Parquet tables.

The camera looks straight down at a tote: the floor is at ``FLOOR_MM``, a rim of ``RIM_PX`` pixels along
the image border stands ``RIM_HEIGHT_MM`` above it (background, like the tote walls), and boxes are flat
tops at a given height, painted in order so that later boxes lie on earlier ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from typing import TYPE_CHECKING

import cv2
import numpy as np
import pyarrow as pa

from pickeval.features.config import FeatureConfig
from pickeval.features.expert import FeatureRow, pick_features
from pickeval.features.scene import Pick, SceneContext, SceneObservation
from pickeval.lake.layout import Partition, part_name
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.parquet import table_layout, write_atomic
from pickeval.lake.transaction import transaction
from pickeval.schemas.camera import Intrinsics
from pickeval.schemas.images import DEFAULT_CODEC, encode_image
from pickeval.schemas.lake import file_schema, pick_key, scene_key
from pickeval.schemas.outcomes import Outcome

if TYPE_CHECKING:
    from pathlib import Path

WIDTH, HEIGHT = 612, 512
FX = FY = 600.0
CX, CY = (WIDTH - 1) / 2.0, (HEIGHT - 1) / 2.0
FLOOR_MM = 1000
RIM_PX = 12
RIM_HEIGHT_MM = 250
CELL_ID = "cell-test"
DATE = "2026-03-02"
BASE_STAMP_NS = 1_772_400_000_000_000_000

# A 2 x 2 gripper: cups 2 cm from the pick point along both axes, 8 mm radius. At 0.9 m depth and
# fx = 600 a cup centre is 13.3 px from the pick point along each axis and its footprint 5.3 px wide.
CUP_X = (0.02, 0.02, -0.02, -0.02)
CUP_Y = (0.02, -0.02, 0.02, -0.02)
CUP_RADIUS = 0.008
ALL_CUPS = 0b1111
CODEC = DEFAULT_CODEC  # the blob codec of the fixture images


@dataclass
class PickSpec:
    target: int
    u: float
    v: float
    z_m: float
    cup_mask: int = ALL_CUPS
    wrist_rotation: float = 0.0
    score: float = 0.5
    outcome: int = 0


@dataclass
class SceneSpec:
    name: str
    index: int
    rgb: np.ndarray
    depth: np.ndarray
    instances: np.ndarray
    segments: list[tuple[int, int, float]]  # (instance_id, semantic_class, confidence)
    picks: list[PickSpec] = field(default_factory=list)
    with_depth: bool = True

    @property
    def stamp_ns(self) -> int:
        return BASE_STAMP_NS + self.index * 1_000_000_000

    @property
    def scene_id(self) -> str:
        return scene_key(CELL_ID, self.stamp_ns)

    def pick_id(self, k: int) -> str:
        return pick_key(CELL_ID, self.attempt_id(k))

    def attempt_id(self, k: int) -> int:
        return self.index * 100 + k


class SceneBuilder:
    def __init__(self, name: str, index: int) -> None:
        self.spec = SceneSpec(
            name=name,
            index=index,
            rgb=np.full((HEIGHT, WIDTH, 3), 90, np.uint8),
            depth=np.full((HEIGHT, WIDTH), FLOOR_MM, np.uint16),
            instances=np.zeros((HEIGHT, WIDTH), np.uint16),
            segments=[],
        )
        rim = np.ones((HEIGHT, WIDTH), bool)
        rim[RIM_PX:-RIM_PX, RIM_PX:-RIM_PX] = False
        self.spec.depth[rim] = FLOOR_MM - RIM_HEIGHT_MM

    def box(
        self,
        instance_id: int,
        u0: int,
        v0: int,
        u1: int,
        v1: int,
        *,
        height_mm: int,
        cls: int = 0,
        slope_mm_per_px: float = 0.0,
    ) -> SceneBuilder:
        """A box top over columns ``u0..u1-1`` and rows ``v0..v1-1``, on top of what is there; flat, or
        rising by ``slope_mm_per_px`` per column from ``height_mm`` at its centre column."""
        s = self.spec
        ramp = slope_mm_per_px * (np.arange(u0, u1) - (u0 + u1 - 1) / 2.0)
        s.depth[v0:v1, u0:u1] = np.rint(FLOOR_MM - height_mm - ramp).astype(np.uint16)[None, :]
        s.instances[v0:v1, u0:u1] = instance_id
        s.rgb[v0:v1, u0:u1] = (40 * instance_id % 255, 200, 255 - 30 * instance_id % 255)
        s.segments.append((instance_id, cls, 0.9))
        return self

    def pick(self, target: int, u: float, v: float, **options: float) -> SceneBuilder:
        """A pick at pixel ``(u, v)``; its z is the depth there."""
        z_m = float(self.spec.depth[round(v), round(u)]) / 1000.0
        self.spec.picks.append(PickSpec(target=target, u=u, v=v, z_m=z_m, **options))  # type: ignore[arg-type]
        return self

    def without_depth(self) -> SceneBuilder:
        self.spec.with_depth = False
        return self

    def build(self) -> SceneSpec:
        return self.spec


def flat_box(index: int = 0) -> SceneSpec:
    """One 120 x 80 px box 100 mm high in the middle of the tote, picked at its centre."""
    return (
        SceneBuilder("flat_box", index)
        .box(1, 246, 216, 366, 296, height_mm=100)
        .pick(1, 305.5, 255.5)
        .build()
    )


def adjacent_boxes(index: int = 1) -> SceneSpec:
    """Box 1 (100 mm) beside box 2 (120 mm), picked 4 px from the shared edge: two cups on each box."""
    return (
        SceneBuilder("adjacent_boxes", index)
        .box(1, 200, 200, 300, 300, height_mm=100)
        .box(2, 300, 200, 400, 300, height_mm=120, cls=5)
        .pick(1, 296.0, 250.0)
        .build()
    )


def edge_box(index: int = 2) -> SceneSpec:
    """A box picked 10 px from its right edge: the right cups hang over the floor."""
    return (
        SceneBuilder("edge_box", index)
        .box(1, 250, 200, 350, 300, height_mm=100)
        .pick(1, 340.0, 250.0)
        .build()
    )


def stacked_boxes(index: int = 3) -> SceneSpec:
    """Box 1 (60 mm) partly under box 2 (140 mm); one pick on each."""
    return (
        SceneBuilder("stacked_boxes", index)
        .box(1, 200, 200, 360, 320, height_mm=60)
        .box(2, 300, 240, 420, 300, height_mm=140, cls=3)
        .pick(1, 250.0, 260.0)
        .pick(2, 360.0, 270.0)
        .build()
    )


def no_depth(index: int = 4) -> SceneSpec:
    """The flat box scene, logged without a depth image."""
    spec = flat_box(index)
    spec.name = "no_depth"
    spec.with_depth = False
    return spec


def empty_segment(index: int = 5) -> SceneSpec:
    """A pick whose target instance does not appear in the instance image."""
    spec = SceneBuilder("empty_segment", index).box(1, 246, 216, 366, 296, height_mm=100).build()
    spec.picks.append(PickSpec(target=7, u=305.5, v=255.5, z_m=0.9))
    return spec


def erode_segments(spec: SceneSpec, px: int = 2) -> SceneSpec:
    """The scene as the bundled cells' perception segments it (`pickeval.sim.sensors`): every pixel
    within ``px`` (Chebyshev) of another label or the background is unassigned, so touching segments
    end up ``2 px + 1`` apart; depth is left as it is."""
    k = 2 * px + 1
    labels = spec.instances.astype(np.float32)
    square = np.ones((k, k), np.uint8)
    boundary = cv2.dilate(labels, square) != cv2.erode(labels, square)
    spec.instances = np.where(boundary, 0, spec.instances).astype(np.uint16)
    return spec


def observation(spec: SceneSpec) -> SceneObservation:
    """The scene as the features see it, without a round trip through Parquet."""
    return SceneObservation(
        scene_id=spec.scene_id,
        intrinsics=Intrinsics(FX, FY, CX, CY, WIDTH, HEIGHT),
        rgb=spec.rgb,
        depth_mm=spec.depth if spec.with_depth else None,
        instances=spec.instances,
        segment_class={i: c for i, c, _ in spec.segments},
        segment_confidence={i: conf for i, _, conf in spec.segments},
    )


def pick(spec: SceneSpec, k: int = 0) -> Pick:
    p = spec.picks[k]
    return Pick(
        pick_id=spec.pick_id(k),
        scene_id=spec.scene_id,
        target_instance_id=p.target,
        pixel_u=p.u,
        pixel_v=p.v,
        z=p.z_m,
        approach=(0.0, 0.0, 1.0),
        wrist_rotation=p.wrist_rotation,
        cup_mask=p.cup_mask,
        gripper_cups=len(CUP_X),
        cup_x=np.array(CUP_X),
        cup_y=np.array(CUP_Y),
        cup_radius=CUP_RADIUS,
        score=p.score,
    )


def features_of(spec: SceneSpec, k: int = 0, config: FeatureConfig | None = None) -> FeatureRow:
    """The expert features of pick ``k`` of ``spec``."""
    config = config or FeatureConfig()
    obs = observation(spec)
    return pick_features(pick(spec, k), obs, SceneContext.from_observation(obs, config), config)


def standard_scenes() -> list[SceneSpec]:
    return [flat_box(), adjacent_boxes(), edge_box(), stacked_boxes(), no_depth(), empty_segment()]


def _table(name: str, rows: list[dict[str, object]]) -> pa.Table:
    schema = file_schema(name)
    return pa.Table.from_pylist(rows, schema=schema)


def write_lake(
    root: Path, scenes: list[SceneSpec], *, tag: str = "a", date: str = DATE, commit: bool = True
) -> Path:
    """Write the scenes' tables into ``root`` as the ingest of a source ``tag`` (hex digits) would:
    one part file per table, ``part-<tag>.parquet``, and with ``commit`` its manifest entry."""
    tables: dict[str, list[dict[str, object]]] = {
        "scenes": [],
        "scene_images": [],
        "segments": [],
        "picks": [],
    }
    source_id = tag
    for s in scenes:
        stamp = datetime.fromtimestamp(s.stamp_ns / 1e9, tz=UTC)
        tables["scenes"].append(
            {
                "scene_id": s.scene_id,
                "stamp": stamp,
                "stamp_ns": s.stamp_ns,
                "source_id": source_id,
                "width": WIDTH,
                "height": HEIGHT,
                "fx": FX,
                "fy": FY,
                "cx": CX,
                "cy": CY,
                "has_rgb": True,
                "has_depth": s.with_depth,
                "has_instances": True,
                "segment_count": len(s.segments),
                "candidate_count": len(s.picks),
            }
        )
        tables["scene_images"].append(
            {
                "scene_id": s.scene_id,
                "codec": CODEC,
                "width": WIDTH,
                "height": HEIGHT,
                "rgb": encode_image(s.rgb, codec=CODEC),
                "depth": encode_image(s.depth, codec=CODEC) if s.with_depth else None,
                "instances": encode_image(s.instances, codec=CODEC),
            }
        )
        for instance_id, cls, conf in s.segments:
            tables["segments"].append(
                {
                    "scene_id": s.scene_id,
                    "instance_id": instance_id,
                    "semantic_class": cls,
                    "class_name": None,
                    "confidence": conf,
                    "pixel_count": int(np.count_nonzero(s.instances == instance_id)),
                }
            )
        for k, p in enumerate(s.picks):
            tables["picks"].append(
                {
                    "pick_id": s.pick_id(k),
                    "scene_id": s.scene_id,
                    "attempt_id": s.attempt_id(k),
                    "attempt_stamp": stamp,
                    "outcome_stamp": stamp,
                    "policy": "standard",
                    "candidate_index": k,
                    "target_instance_id": p.target,
                    "pixel_u": p.u,
                    "pixel_v": p.v,
                    "x": (p.u - CX) * p.z_m / FX,
                    "y": (p.v - CY) * p.z_m / FY,
                    "z": p.z_m,
                    "approach_x": 0.0,
                    "approach_y": 0.0,
                    "approach_z": 1.0,
                    "wrist_rotation": p.wrist_rotation,
                    "cup_mask": p.cup_mask,
                    "cup_count": p.cup_mask.bit_count(),  # as the ingest writes it: active cups
                    "score": p.score,
                    "cup_x": list(CUP_X),
                    "cup_y": list(CUP_Y),
                    "cup_radius": CUP_RADIUS,
                    "outcome": p.outcome,
                    "outcome_code": Outcome(p.outcome).code_name,
                    "label": p.outcome == 0,
                    "lifted_instance_ids": [p.target] if p.outcome == 0 else [],
                    "duration": 4.0,
                    "source_id": source_id,
                }
            )
    written: dict[str, Path] = {}
    for name, rows in tables.items():
        folder = root / Partition(CELL_ID, date).folder(name)
        layout = (
            replace(table_layout(name), row_group_size=2) if name == "scene_images" else table_layout(name)
        )
        write_atomic(_table(name, rows), folder / part_name(tag), layout)
        written[name] = folder / part_name(tag)
    if commit:
        with transaction(root, app_id="tests scenes") as tx:
            for name, path in written.items():
                tx.add(name, [path])
            entry = ManifestEntry(tag, f"{tag}.mcap", 1, "mcap", "ok", {"rows": {"scenes": len(scenes)}})
            tx.manifest.record(entry)
    return root
