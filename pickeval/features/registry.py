"""The expert feature set: every feature's name, unit, kind and meaning, in one place.

``FEATURES`` is the registry; the column order of the ``features`` table follows it. All features are
``float32`` so that a missing value is ``NaN`` (a count of ``NaN`` means "could not be computed", never
"zero"); ``kind`` says how a model should read the number (``categorical`` values are class indices).

Bump ``FEATURE_SET_VERSION`` whenever a feature is added, removed, renamed, or its computation changes
in a way that changes values: ``pickeval features`` recomputes every pick whose rows carry an older
version, and readers select rows of the version they were trained on.

Versions:

- v1: the first feature set.
- v2: ``occlusion_share`` measures the share of the target's border covered by higher items within
  ``occlusion_ring_px`` (8 px) of it. v1 looked at a 3-px ring outside the target, which never reaches
  a neighbouring segment across the gap the segmentation leaves between touching items (5 px and more
  on the bundled cells), so it was 0 for every pick there.

``note`` says what a reader of the numbers should know beyond the description: above all, which
features are constant on the bundled synthetic cells (``item-cell``, ``package-cell``) and why, so that
an importance of zero is read as "nothing to learn here", not as "irrelevant in general".

Conventions used in the descriptions:

- *camera frame*: x right, y down, z along the optical axis away from the camera (metres).
- *height*: distance above the tote floor along the optical axis, ``floor_depth - depth``, where the
  floor depth is estimated per scene (see :mod:`pickeval.features.tote`).
- *target*: the instance segment the pick was planned on (``target_instance_id``).
- *neighbour*: any other instance segment; *background*: instance id 0 or outside the image.
- *active cups*: cups whose bit is set in ``cup_mask``; footprints are disks of ``cup_radius`` projected
  at the pick depth (:mod:`pickeval.schemas.gripper`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import pyarrow as pa

from pickeval.schemas.lake import PARTITION_COLUMNS, with_format_version

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

FEATURE_SET_VERSION = 2
"""Version of the expert feature set; recorded in every row and in the file metadata."""

FEATURE_SET_VERSION_KEY = b"pickeval.feature_set_version"

_FILE_PREFIX = "part-f"


def feature_file_name(digest: str, *, version: int = FEATURE_SET_VERSION) -> str:
    """The name of a ``features`` data file: its feature set version is part of it, so that a reader
    of one version reads only its files (those of another version may lack some of its columns)."""
    return f"{_FILE_PREFIX}{version}-{digest}.parquet"


def of_feature_set(version: int) -> Callable[[Path], bool]:
    """A test of whether a ``features`` data file holds rows of feature set ``version``."""
    prefix = f"{_FILE_PREFIX}{version}-"
    return lambda path: path.name.startswith(prefix)


Kind = Literal["continuous", "count", "share", "categorical", "angle"]


@dataclass(frozen=True)
class Feature:
    name: str
    unit: str
    kind: Kind
    group: str
    description: str
    note: str = ""  # e.g. constant on the bundled cells: why, and what would make it informative


def _f(name: str, unit: str, kind: Kind, group: str, description: str, *, note: str = "") -> Feature:
    return Feature(name=name, unit=unit, kind=kind, group=group, description=description, note=note)


# Why the cup footprint features are constant on the bundled cells (see `Feature.note`).
_PICKER_CUPS_ON_SEGMENT = (
    "the bundled cells' picker activates only cups whose centre and ring lie on the target segment, "
    "the segment these features read"
)
_CUPS_INFORMATIVE = (
    "informative for a picker that activates cups across an edge, or for features computed from another "
    "segmentation than the picker's"
)


FEATURES: tuple[Feature, ...] = (
    # --- picker: what the engineered picker decided --------------------------------------------------
    _f("picker_score", "1", "continuous", "picker", "the engineered picker's score of the candidate"),
    _f("approach_angle_deg", "deg", "angle", "picker", "angle between the approach and the optical axis"),
    _f("wrist_rotation_rad", "rad", "angle", "picker", "wrist rotation about the optical axis"),
    # --- cups: where the activated cups land ---------------------------------------------------------
    _f(
        "gripper_cups",
        "1",
        "count",
        "cups",
        "cups of the gripper (logged cup positions)",
        note="constant on the bundled cells (one 8-cup gripper); informative in a lake of cells with "
        "different grippers",
    ),
    _f("active_cups", "1", "count", "cups", "cups activated by cup_mask"),
    _f(
        "cups_on_target",
        "1",
        "count",
        "cups",
        "active cups whose footprint lies wholly (>= on_target_min_share) on the target",
        note=f"equals active_cups on the bundled cells: {_PICKER_CUPS_ON_SEGMENT}; {_CUPS_INFORMATIVE}",
    ),
    _f(
        "cups_on_neighbour",
        "1",
        "count",
        "cups",
        "active cups whose footprint lies wholly (>= on_target_min_share) on neighbour segments",
        note=f"constant 0 on the bundled cells: {_PICKER_CUPS_ON_SEGMENT}; {_CUPS_INFORMATIVE}",
    ),
    _f(
        "cup_target_share",
        "1",
        "share",
        "cups",
        "share of the active cups' footprint area on the target",
        note=f"1 on the bundled cells (>= 0.99 where a footprint covers a hole of the segment): "
        f"{_PICKER_CUPS_ON_SEGMENT}; {_CUPS_INFORMATIVE}",
    ),
    _f(
        "cup_neighbour_share",
        "1",
        "share",
        "cups",
        "share of the active cups' footprint area on neighbours",
        note=f"constant 0 on the bundled cells: {_PICKER_CUPS_ON_SEGMENT}; {_CUPS_INFORMATIVE}",
    ),
    _f(
        "cup_background_share",
        "1",
        "share",
        "cups",
        "share of the active cups' footprint area on background or outside the image",
        note=f"0 on the bundled cells (> 0 only where a footprint covers a hole of the segment): "
        f"{_PICKER_CUPS_ON_SEGMENT}; {_CUPS_INFORMATIVE}",
    ),
    _f(
        "cup_ring_valid_share",
        "1",
        "share",
        "cups",
        "share of the ring samples (cup radius, ring_samples angles per cup) with valid depth",
    ),
    _f(
        "cup_planarity_mean_mm",
        "mm",
        "continuous",
        "cups",
        "mean over active cups of the RMS depth residual of the ring's 3-D points about their fitted plane",
    ),
    _f("cup_planarity_max_mm", "mm", "continuous", "cups", "max over active cups of the ring plane residual"),
    _f(
        "cup_tilt_mean_deg",
        "deg",
        "angle",
        "cups",
        "mean over active cups of the angle between the ring's fitted plane normal and the approach",
    ),
    _f("cup_tilt_max_deg", "deg", "angle", "cups", "max over active cups of the ring plane tilt"),
    # --- surface at the pick point -------------------------------------------------------------------
    _f(
        "surface_normal_angle_deg",
        "deg",
        "angle",
        "surface",
        "angle between the target's local surface normal (plane fit within surface_radius_px) and the "
        "optical axis",
    ),
    _f(
        "approach_normal_angle_deg",
        "deg",
        "angle",
        "surface",
        "angle between the local surface normal and the approach direction",
    ),
    _f(
        "surface_curvature_per_m",
        "1/m",
        "continuous",
        "surface",
        "absolute mean curvature of a quadric z(x, y) fitted to the local patch",
    ),
    _f(
        "surface_roughness_mm",
        "mm",
        "continuous",
        "surface",
        "RMS depth residual of the local patch about its fitted plane",
    ),
    _f(
        "depth_gradient_mm_per_px",
        "mm/px",
        "continuous",
        "surface",
        "mean depth gradient magnitude in the patch around the pick point (all segments; edges raise it)",
    ),
    _f(
        "segment_valid_depth_share",
        "1",
        "share",
        "surface",
        "share of the target's pixels with valid depth (low on transparent or dark items)",
    ),
    # --- item: the target segment --------------------------------------------------------------------
    _f("segment_area_px", "px", "count", "item", "pixels of the target segment in the instance image"),
    _f("segment_area_cm2", "cm^2", "continuous", "item", "target area projected at the pick depth"),
    _f("bbox_width_px", "px", "count", "item", "width of the target's axis-aligned bounding box"),
    _f("bbox_height_px", "px", "count", "item", "height of the target's axis-aligned bounding box"),
    _f("aspect_ratio", "1", "continuous", "item", "long over short side of the target's min-area rectangle"),
    _f("solidity", "1", "share", "item", "target area over the area of its convex hull"),
    _f("segment_components", "1", "count", "item", "connected components of the target (split by occluders)"),
    _f("semantic_class", "1", "categorical", "item", "semantic class index 0..8 of the target"),
    _f("segment_confidence", "1", "share", "item", "segmentation confidence of the target"),
    # --- placement: where the item lies in the tote --------------------------------------------------
    _f("centroid_distance_px", "px", "continuous", "placement", "pick point to the target's centroid"),
    _f(
        "centroid_distance_norm",
        "1",
        "continuous",
        "placement",
        "centroid distance over the target's equivalent radius sqrt(area / pi)",
    ),
    _f(
        "floor_depth_m",
        "m",
        "continuous",
        "placement",
        "estimated depth of the tote floor in the scene",
        note="constant on the bundled cells (1.2 m: one camera mount over one tote model, the floor always "
        "visible); informative across cells with other mounts or totes, or where items hide the floor",
    ),
    _f("pick_height_m", "m", "continuous", "placement", "height of the pick point above the tote floor"),
    _f("segment_height_m", "m", "continuous", "placement", "median height of the target above the floor"),
    _f("item_count", "1", "count", "placement", "instance segments in the scene"),
    _f(
        "height_rank",
        "1",
        "count",
        "placement",
        "rank of the target by mean height among the scene's segments, 1 = highest",
    ),
    _f("height_rank_norm", "1", "share", "placement", "(height_rank - 1) / (item_count - 1); 0 = on top"),
    _f(
        "occlusion_share",
        "1",
        "share",
        "placement",
        "share of the target's border pixels with a pixel of another segment within occlusion_ring_px "
        "that stands occlusion_margin_mm higher than the target there: items resting on the target, "
        "or taller items against its edge (a top-down view cannot tell the two apart)",
    ),
    _f(
        "neighbours_in_radius",
        "1",
        "count",
        "placement",
        "other segments with a pixel within neighbour_radius_m of the pick point",
    ),
    _f(
        "wall_distance_px",
        "px",
        "continuous",
        "placement",
        "pick point to the nearest side of the estimated tote rectangle (see pickeval.features.tote)",
    ),
    _f("wall_distance_m", "m", "continuous", "placement", "wall distance projected at the pick depth"),
)

FEATURE_NAMES: tuple[str, ...] = tuple(f.name for f in FEATURES)
FEATURES_BY_NAME: dict[str, Feature] = {f.name: f for f in FEATURES}

_KEY_FIELDS = [
    pa.field("pick_id", pa.string(), nullable=False),
    pa.field("scene_id", pa.string(), nullable=False),
    # The source of the picks row the features were computed from: a changed source makes them stale.
    pa.field("source_id", pa.string()),
    pa.field("feature_set_version", pa.int32(), nullable=False),
    # Semicolon-separated reasons why some features are NaN (e.g. "missing_depth"); null when none are.
    pa.field("nan_reason", pa.string()),
]


def features_file_schema() -> pa.Schema:
    """Schema of one Parquet file of the ``features`` table (partition columns live in the path),
    stamped with the feature set version in force when called: writers look it up here, once, so a
    version change (or a test that patches it) reaches every file they write."""
    return with_format_version(
        pa.schema([*_KEY_FIELDS, *(pa.field(name, pa.float32()) for name in FEATURE_NAMES)])
    ).with_metadata(
        {
            **(with_format_version(pa.schema([])).metadata or {}),
            FEATURE_SET_VERSION_KEY: str(FEATURE_SET_VERSION).encode(),
        }
    )


FEATURES_FILE_SCHEMA: pa.Schema = features_file_schema()
"""The file schema of this release's feature set (see `features_file_schema`)."""

FEATURES_SCHEMA: pa.Schema = pa.schema(
    [
        *FEATURES_FILE_SCHEMA,
        pa.field(PARTITION_COLUMNS[0], pa.string(), nullable=False),
        pa.field(PARTITION_COLUMNS[1], pa.string()),
    ],
    metadata=FEATURES_FILE_SCHEMA.metadata,
)
"""Schema of the ``features`` table as readers see it, partition columns included."""


def feature_table_markdown() -> str:
    """The registry as a Markdown table (for docs and ``pickeval features --list``)."""
    lines = [
        f"Expert features, feature set v{FEATURE_SET_VERSION}:",
        "",
        "| feature | unit | kind | group | description | note |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| `{f.name}` | {f.unit} | {f.kind} | {f.group} | {f.description} | {f.note} |" for f in FEATURES
    ]
    return "\n".join(lines)
