"""Local crops of a pick for the deep model: RGB, depth, semantic map and the pick-location image.

Geometry. A crop window is a square ``[x0, x0 + side) x [y0, y0 + side)`` at native resolution, which
may reach beyond the image; it is resized to ``crop_size x crop_size``. Crop pixel ``j`` (column or row)
shows native pixel ``x0 + floor((j + 0.5) * side / crop_size)`` for depth, semantic map and instances
(nearest neighbour, so depth values stay real measurements and ids stay ids); RGB is resampled over the
same footprint (bilinear, or area-averaged where the window is at least twice the crop size). A native
point ``u`` (pixel centres at integers) lands at crop coordinate ``(u - x0 + 0.5) * crop_size / side -
0.5`` (:meth:`CropWindow.to_crop`; :meth:`CropWindow.to_native` maps back). Outside the image every
modality is ``0``: black RGB, invalid depth, background.

Modalities (all ``crop_size x crop_size``):

- ``rgb``: ``uint8`` x3, RGB order.
- ``depth``: ``uint16`` millimetres along the optical axis, ``0`` invalid (see
  :mod:`pickeval.features.depth` for :func:`~pickeval.features.depth.normalise_depth` and
  :mod:`pickeval.features.tote` for the floor).
- ``semantic``: ``uint8``, semantic class index + 1 of the instance at the pixel, ``0`` background or an
  instance the segments table does not know.
- ``pick_location``: ``uint8``, ``255`` on a ``pick_square_px`` square centred on the pick point,
  optionally ``128`` on the active cups' footprints, ``0`` elsewhere.

The pick-location image has two forms, so that the deep model's ablations can compare them:

- *point* (the default, as the Amazon Robotics paper has it): one channel holding a small square of
  pixels at the pick point. The network learns where the gripper goes, and must learn from the pixels
  around it how the cups land.
- *cups* (``pick_image_cups = true`` in the ``[features]`` settings): the same square plus the active
  cups' footprints, disks of the cup radius projected at the pick depth (``128``): the contact the cup
  features measure by hand, handed to the network.

The form is recorded in each crops file's metadata (``pickeval.crop_params``), not in the row key
(``variant``, ``crop_size``, ``padding_px``): compute each form into its own copy of the lake (or rerun
``pickeval features --force`` with the other setting) and compare models on the same split.

The local window is the target's bounding box plus ``padding_px`` on every side, made square around the
box centre (the shorter side grows). The global variant is the whole scene letterboxed to a square.
The native variant (:func:`native_window`) is a ``crop_size`` square of the camera's own pixels centred
on the pick point: its side equals the crop size, so no modality is resampled (crop pixel ``j`` is
native pixel ``x0 + j``) and the fine texture the local crop's shrinking averages away is kept. Where
it reaches past the image border the pixels are ``0`` as everywhere; :func:`inside_mask` says which
pixels lie inside the image, so a model can tell padding from black.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pickeval.errors import ConfigError

CROP_SET_VERSION = 1
"""Version of the crop geometry and encoding; recorded in every row of the ``crops`` table."""

PICK_VALUE = 255
CUP_VALUE = 128


@dataclass(frozen=True)
class CropWindow:
    """A square window at native resolution; may reach outside the image."""

    x0: int
    y0: int
    side: int

    def __post_init__(self) -> None:
        if self.side < 1:
            msg = f"crop window side must be at least 1 px, got {self.side}"
            raise ConfigError(msg)

    def to_crop(self, u: float, v: float, crop_size: int) -> tuple[float, float]:
        """Native pixel coordinates to crop pixel coordinates."""
        scale = crop_size / self.side
        return (u - self.x0 + 0.5) * scale - 0.5, (v - self.y0 + 0.5) * scale - 0.5

    def to_native(self, cu: float, cv: float, crop_size: int) -> tuple[float, float]:
        """Crop pixel coordinates back to native pixel coordinates."""
        scale = self.side / crop_size
        return (cu + 0.5) * scale - 0.5 + self.x0, (cv + 0.5) * scale - 0.5 + self.y0

    def contains(self, box: tuple[int, int, int, int]) -> bool:
        """Whether the pixel box ``(x0, y0, x1, y1)`` (exclusive ends) lies wholly inside."""
        bx0, by0, bx1, by1 = box
        return self.x0 <= bx0 and self.y0 <= by0 and bx1 <= self.x0 + self.side and by1 <= self.y0 + self.side


def square_window(
    box: tuple[int, int, int, int], *, padding_px: int, centre: tuple[float, float] | None = None
) -> CropWindow:
    """The square of side ``max(box w, box h) + 2 padding`` around ``centre`` (default: the box centre),
    enlarged where needed so that the whole box stays inside."""
    bx0, by0, bx1, by1 = box
    if bx1 <= bx0 or by1 <= by0:
        msg = f"box {box} is empty; it must be (x0, y0, x1, y1) with x1 > x0 and y1 > y0"
        raise ValueError(msg)
    cx, cy = centre if centre is not None else ((bx0 + bx1) / 2.0, (by0 + by1) / 2.0)
    half = max((max(bx1 - bx0, by1 - by0) + 2 * padding_px) / 2.0, cx - bx0, bx1 - cx, cy - by0, by1 - cy)
    x0, y0 = math.floor(cx - half), math.floor(cy - half)
    side = max(math.ceil(cx + half) - x0, math.ceil(cy + half) - y0)
    return CropWindow(x0=x0, y0=y0, side=side)


def global_window(width: int, height: int) -> CropWindow:
    """The whole image, centred in a square of side ``max(width, height)``."""
    side = max(width, height)
    return CropWindow(x0=(width - side) // 2, y0=(height - side) // 2, side=side)


def native_window(pick_uv: tuple[float, float], crop_size: int) -> CropWindow:
    """The ``crop_size`` square of native pixels centred on the pick point (the pixel holding it lands
    at crop pixel ``crop_size // 2``)."""
    u, v = round(pick_uv[0]), round(pick_uv[1])
    return CropWindow(x0=u - crop_size // 2, y0=v - crop_size // 2, side=crop_size)


def inside_mask(window: CropWindow, crop_size: int, width: int, height: int) -> np.ndarray:
    """``uint8`` ``crop_size`` square: ``1`` where the crop pixel samples a pixel of the
    ``width x height`` image, ``0`` where the window reaches past its border (padding)."""
    sampling = NearestSampling.of(window, crop_size, (height, width))
    mask = np.ones((crop_size, crop_size), dtype=np.uint8)
    if sampling.rows_out is not None:
        mask[sampling.rows_out] = 0
    if sampling.cols_out is not None:
        mask[:, sampling.cols_out] = 0
    return mask


def _sample_indices(
    start: int, side: int, crop_size: int, limit: int
) -> tuple[np.ndarray, np.ndarray | None]:
    """Native indices sampled by each crop pixel along one axis, and which lie outside the image
    (``None`` when all lie inside)."""
    idx = start + np.floor((np.arange(crop_size) + 0.5) * (side / crop_size)).astype(np.int64)
    outside = (idx < 0) | (idx >= limit)
    return np.clip(idx, 0, limit - 1), outside if outside.any() else None


@dataclass(frozen=True)
class NearestSampling:
    """The native rows and columns a window samples at one crop size, shared by every nearest-neighbour
    modality of the same image size (computing them costs more than the gather itself)."""

    rows: np.ndarray
    cols: np.ndarray
    rows_out: np.ndarray | None
    cols_out: np.ndarray | None

    @classmethod
    def of(cls, window: CropWindow, crop_size: int, shape: tuple[int, ...]) -> NearestSampling:
        rows, rows_out = _sample_indices(window.y0, window.side, crop_size, shape[0])
        cols, cols_out = _sample_indices(window.x0, window.side, crop_size, shape[1])
        return cls(rows, cols, rows_out, cols_out)

    def gather(self, image: np.ndarray) -> np.ndarray:
        """The crop of ``image``; ``0`` outside it."""
        # Columns sliced to the window first, so the row gather copies window-wide rows, not whole rows.
        c0 = int(self.cols[0])
        out: np.ndarray = image[:, c0 : int(self.cols[-1]) + 1][self.rows][:, self.cols - c0]
        if self.rows_out is not None:
            out[self.rows_out] = 0
        if self.cols_out is not None:
            out[:, self.cols_out] = 0
        return out


def crop_nearest(image: np.ndarray, window: CropWindow, crop_size: int) -> np.ndarray:
    """Nearest-neighbour crop (depth, ids, masks); ``0`` outside the image."""
    return NearestSampling.of(window, crop_size, image.shape).gather(image)


def crop_area(image: np.ndarray, window: CropWindow, crop_size: int) -> np.ndarray:
    """Area-averaged crop (RGB); ``0`` outside the image."""
    height, width = image.shape[:2]
    ix0, iy0 = max(window.x0, 0), max(window.y0, 0)
    ix1, iy1 = min(window.x0 + window.side, width), min(window.y0 + window.side, height)
    if (ix0, iy0, ix1, iy1) == (window.x0, window.y0, window.x0 + window.side, window.y0 + window.side):
        region = image[iy0:iy1, ix0:ix1]
    else:
        region = np.zeros((window.side, window.side, *image.shape[2:]), dtype=image.dtype)
        if ix1 > ix0 and iy1 > iy0:
            region[iy0 - window.y0 : iy1 - window.y0, ix0 - window.x0 : ix1 - window.x0] = image[
                iy0:iy1, ix0:ix1
            ]
    if window.side == crop_size:  # the native view: the camera's own pixels, never resampled
        return np.ascontiguousarray(region)
    # Area averaging where the window shrinks by 2x or more (against aliasing); bilinear below, where
    # it looks the same and costs a fifth.
    interpolation = cv2.INTER_AREA if window.side >= 2 * crop_size else cv2.INTER_LINEAR
    return cv2.resize(region, (crop_size, crop_size), interpolation=interpolation)


def pick_location_image(
    window: CropWindow,
    crop_size: int,
    pick_uv: tuple[float, float],
    *,
    square_px: int,
    cups_uv: tuple[np.ndarray, np.ndarray] | None = None,
    cup_radius_px: float = 0.0,
) -> np.ndarray:
    """The pick-location channel: a ``square_px`` square at the pick point, optional cup disks."""
    out = np.zeros((crop_size, crop_size), dtype=np.uint8)
    if cups_uv is not None and cup_radius_px > 0:
        radius = max(round(cup_radius_px * crop_size / window.side), 1)
        for u, v in zip(*cups_uv, strict=True):
            cu, cv = window.to_crop(float(u), float(v), crop_size)
            cv2.circle(out, (round(cu), round(cv)), radius, CUP_VALUE, thickness=-1)
    cu, cv = window.to_crop(pick_uv[0], pick_uv[1], crop_size)
    c0, r0 = round(cu) - square_px // 2, round(cv) - square_px // 2
    out[max(r0, 0) : max(r0 + square_px, 0), max(c0, 0) : max(c0 + square_px, 0)] = PICK_VALUE
    return out


@dataclass(frozen=True)
class NativeSample:
    """One pick's native-resolution inputs to cropping (and to augmentation)."""

    rgb: np.ndarray | None  # HxWx3 uint8
    depth_mm: np.ndarray | None  # HxW uint16
    instances: np.ndarray  # HxW uint16
    class_lut: np.ndarray  # instance id -> class + 1, uint8
    target_box: tuple[int, int, int, int]  # (x0, y0, x1, y1), exclusive ends
    pick_uv: tuple[float, float]
    cups_uv: tuple[np.ndarray, np.ndarray] | None = None
    cup_radius_px: float = 0.0


@dataclass(frozen=True)
class CropSet:
    """All modalities cut with one window."""

    window: CropWindow
    rgb: np.ndarray | None
    depth: np.ndarray | None
    semantic: np.ndarray
    pick_location: np.ndarray


def make_crops(
    sample: NativeSample, window: CropWindow, crop_size: int, *, pick_square_px: int, draw_cups: bool
) -> CropSet:
    """Cut every modality of ``sample`` with the same ``window``."""
    sampling = NearestSampling.of(window, crop_size, sample.instances.shape)
    ids = sampling.gather(sample.instances)
    # Ids beyond the lookup are unknown instances: clipped onto an appended 0. np.take with mode="clip"
    # skips the bounds check and the index copy of fancy indexing (a quarter of the time).
    semantic = np.take(np.append(sample.class_lut, np.uint8(0)), ids, mode="clip")
    depth = None
    if sample.depth_mm is not None:
        same = sample.depth_mm.shape == sample.instances.shape
        depth = (sampling if same else NearestSampling.of(window, crop_size, sample.depth_mm.shape)).gather(
            sample.depth_mm
        )
    return CropSet(
        window=window,
        rgb=crop_area(sample.rgb, window, crop_size) if sample.rgb is not None else None,
        depth=depth,
        semantic=semantic,
        pick_location=pick_location_image(
            window,
            crop_size,
            sample.pick_uv,
            square_px=pick_square_px,
            cups_uv=sample.cups_uv if draw_cups else None,
            cup_radius_px=sample.cup_radius_px,
        ),
    )
