"""Sensors of the cell: RGB, depth and the perception's instance segmentation, rendered from the truth.

- RGB: per-item colour times the item's albedo map (print stripes, weave, fuzz, wrinkles, handling marks,
  the tint of a filled container; see :mod:`pickeval.sim.looks`), Lambertian shading from height-map
  normals, the item's specular gloss (film, glass, gloss streaks of loose wrap), plus Gaussian sensor noise.
- Depth (uint16, mm along the optical axis, 0 = invalid): ``floor_distance - height`` with noise
  ``sigma = depth_sigma_mm * (z / floor_distance)^2``; pixels at depth discontinuities read invalid
  with ``edge_hole_probability``; transparent and dark items lose most of their depth, glass and the
  specular folds of loose film part of it, in blobs weighted by the item's dropout map.
- Instances (uint16, 0 = background): the visible items with realistic errors: eroded borders, tiny
  fragments dropped, adjacent segments merged and segments split in two, each at
  ``segmentation_error_rate``; the segments' confidence is lower where errors were made.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from pickeval.sim.catalogue import Item
    from pickeval.sim.config import CameraConfig, NoiseConfig
    from pickeval.sim.tote import ToteRender

_LIGHT = np.array([0.35, -0.25, 0.9], dtype=np.float32)
_LIGHT /= np.linalg.norm(_LIGHT)
_FLOOR_COLOUR = np.array([0.18, 0.2, 0.24], dtype=np.float32)  # blue-grey plastic tote
_WALL_COLOUR = np.array([0.25, 0.28, 0.34], dtype=np.float32)
_OUTSIDE_COLOUR = np.array([0.35, 0.35, 0.33], dtype=np.float32)


@dataclass
class Segmentation:
    """The perception's view of the scene."""

    instances: np.ndarray  # HxW uint16
    segment_ids: np.ndarray  # observed instance ids, int64
    segment_class: np.ndarray  # semantic class per segment
    segment_confidence: np.ndarray  # float32
    segment_pixels: np.ndarray  # int64
    true_uids: list[list[int]]  # item uids behind each segment (several for a merged segment)


_WALL_ROW = -2
_OUTSIDE_ROW = -1


def _item_table(items: list[Item], top: np.ndarray, height: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel row into a table of item properties; row 0 is the tote floor, the last two wall and outside.

    Columns: r, g, b (transparent items and glass already blended with the floor that shows through).
    """
    table = np.zeros((len(items) + 3, 3), dtype=np.float32)
    table[0, 0:3] = _FLOOR_COLOUR
    table[_WALL_ROW, 0:3] = _WALL_COLOUR
    table[_OUTSIDE_ROW, 0:3] = _OUTSIDE_COLOUR
    lut = np.zeros(max((it.uid for it in items), default=0) + 2, dtype=np.int32)
    for i, it in enumerate(items, start=1):
        lut[it.uid] = i
        colour = np.array(it.look.colour, dtype=np.float32)
        if it.transparent:
            colour = 0.45 * colour + 0.55 * _FLOOR_COLOUR
        elif it.look.glass:
            colour = 0.7 * colour + 0.3 * _FLOOR_COLOUR
        table[i] = colour
    row = lut[np.clip(top, 0, lut.size - 1)]
    row[top == 0] = 0
    row[top < 0] = len(items) + 1
    row[(top < 0) & (height < 0)] = len(items) + 2
    # np.take wants platform-size indices; converting once saves a conversion per lookup.
    return row.astype(np.intp), np.ascontiguousarray(table.T)


def _frame_seed(rng: np.random.Generator) -> int:
    """The one draw a colour frame takes from the sensor stream (its noise comes from OpenCV)."""
    return int(rng.integers(2**31))


def skip_rgb(rng: np.random.Generator) -> None:
    """Take from ``rng`` what `render_rgb` would, without rendering: a cell that skips colour then
    draws the same depth, segmentation, candidates and outcomes as one that renders it."""
    _frame_seed(rng)


def render_rgb(
    truth: ToteRender,
    items: list[Item],
    camera: CameraConfig,
    noise: NoiseConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """The colour image (HxWx3 uint8, RGB). Computed per channel on 2-D arrays, which is what is fast."""
    row, columns = _item_table(items, truth.top_uid, truth.height)

    def per_pixel(k: int) -> np.ndarray:
        return np.take(columns[k], row)

    # Lambertian shading from the height-map normal n = (-dh/dx, -dh/dy, 1) / |n|.
    scale = 1.0 / (8.0 * camera.metres_per_pixel)
    gx = cv2.Sobel(truth.height, cv2.CV_32F, 1, 0, ksize=3, scale=scale)
    gy = cv2.Sobel(truth.height, cv2.CV_32F, 0, 1, ksize=3, scale=scale)
    lambert = np.clip((_LIGHT[2] - gx * _LIGHT[0] - gy * _LIGHT[1]) / np.sqrt(gx * gx + gy * gy + 1.0), 0, 1)
    shade = (0.35 + 0.75 * lambert) * 255.0
    # What all three channels share: the sheen of glossy items under the cell's diffuse light and their
    # highlight where the surface faces the lamp; the colour itself is scaled by the albedo.
    common = truth.gloss * ((cv2.pow(lambert, 40) + np.float32(0.15)) * np.float32(0.8 * 255.0))
    shade *= truth.albedo
    # OpenCV's generator is several times faster than numpy's for a full frame; it is seeded from
    # the cell's own stream, so the frame stays a function of the seed.
    cv2.setRNGSeed(_frame_seed(rng))
    channels = []
    sensor = np.empty(row.shape, dtype=np.float32)
    for c in range(3):
        cv2.randn(sensor, np.zeros(1), np.full(1, noise.rgb_sigma))
        channels.append(cv2.convertScaleAbs(per_pixel(c) * shade + common + sensor))
    frame: np.ndarray = cv2.merge(channels)
    return frame


def render_depth(
    truth: ToteRender, items: list[Item], camera: CameraConfig, noise: NoiseConfig, rng: np.random.Generator
) -> np.ndarray:
    """The depth image (HxW uint16, mm, 0 = invalid)."""
    z = camera.floor_distance_m - truth.height
    relative = z * np.float32(1.0 / camera.floor_distance_m)
    # Unit-variance noise from OpenCV's generator (seeded from the cell's stream), scaled per pixel.
    cv2.setRNGSeed(int(rng.integers(2**31)))
    unit = np.empty(z.shape, dtype=np.float32)
    cv2.randn(unit, np.zeros(1), np.ones(1))
    z = z + unit * (relative * relative * np.float32(noise.depth_sigma_mm * 1e-3))
    valid = np.ones(z.shape, dtype=bool)
    # Holes at depth discontinuities, where structured light or stereo loses the match.
    step = cv2.morphologyEx(truth.height, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
    edges = cv2.dilate((step > 0.012).astype(np.uint8), np.ones((2, 2), np.uint8))
    edge_v, edge_u = np.nonzero(edges)
    lost = rng.random(edge_v.size) < noise.edge_hole_probability
    valid[edge_v[lost], edge_u[lost]] = False
    # Missing data comes in blobs, not salt-and-pepper: smooth noise below a per-pixel share is lost.
    # The share follows the item's dropout map (transparent walls, glass, folds of loose film) and its
    # darkness; blobs are about 10 px: coarse noise, smoothly upsampled.
    share = truth.dropout * np.float32(noise.transparent_missing)
    dark = [it.uid for it in items if it.dark and not it.transparent]
    if dark and noise.dark_missing > 0:
        share = np.maximum(share, np.isin(truth.top_uid, dark) * np.float32(noise.dark_missing))
    if share.any():
        coarse = rng.random((z.shape[0] // 8, z.shape[1] // 8), dtype=np.float32)
        field = cv2.resize(coarse, (z.shape[1], z.shape[0]), interpolation=cv2.INTER_CUBIC)
        valid &= field >= share
    depth_mm: np.ndarray = np.clip(np.rint(z * np.float32(1000.0)), 0, 65535).astype(np.uint16)
    depth_mm[~valid] = 0
    return depth_mm


def segment(
    truth: ToteRender, items: list[Item], noise: NoiseConfig, rng: np.random.Generator
) -> Segmentation:
    """The instance segmentation of the perception, with errors."""
    top = truth.top_uid
    by_uid = {it.uid: it for it in items}
    labels = np.where(top > 0, top, 0).astype(np.int32)
    present = np.flatnonzero(np.bincount(labels.ravel()))
    groups: dict[int, list[int]] = {int(u): [int(u)] for u in present if u > 0}
    # Merges: an item swallowed by a touching neighbour of the same class is a classic segmentation error.
    rate = noise.segmentation_error_rate
    if rate > 0 and len(groups) > 1:
        kernel = np.ones((5, 5), np.uint8)
        for uid in list(groups):
            if uid not in groups or rng.random() >= rate / 2:
                continue
            ring = (
                cv2.dilate((labels == uid).astype(np.uint8), kernel).astype(bool)
                & (labels != uid)
                & (labels > 0)
            )
            neighbours = np.unique(labels[ring])
            if neighbours.size:
                other = int(neighbours[rng.integers(neighbours.size)])
                labels[labels == uid] = other
                groups[other] = groups.get(other, [other]) + groups.pop(uid)
    split_of: dict[int, int] = {}
    next_label = int(labels.max()) + 1
    if rate > 0:
        for uid in list(groups):
            if rng.random() >= rate / 2:
                continue
            vs, us = np.nonzero(labels == uid)
            if vs.size < 4 * noise.min_segment_px:
                continue
            angle = rng.uniform(0, np.pi)
            side = (us - us.mean()) * np.cos(angle) + (vs - vs.mean()) * np.sin(angle) > 0
            labels[vs[side], us[side]] = next_label
            groups[next_label] = list(groups[uid])
            split_of[next_label] = uid
            split_of[uid] = next_label
            next_label += 1
    # Eroded borders: pixels next to another label or the background are unassigned.
    if noise.erosion_px > 0:
        k = 2 * noise.erosion_px + 1
        lab = labels.astype(np.float32)
        boundary = cv2.dilate(lab, np.ones((k, k), np.uint8)) != cv2.erode(lab, np.ones((k, k), np.uint8))
        labels = np.where(boundary, 0, labels)
    ids, counts = np.unique(labels[labels > 0], return_counts=True)
    keep = ids[counts >= noise.min_segment_px]
    out = np.zeros(labels.shape, dtype=np.uint16)
    seg_ids, seg_cls, seg_conf, seg_px, seg_uids = [], [], [], [], []
    order = rng.permutation(keep.size)  # observed ids carry no information about drop order
    lut = np.zeros(int(labels.max()) + 1, dtype=np.uint16)
    for new_id, j in enumerate(order, start=1):
        lab_id = int(keep[j])
        lut[lab_id] = new_id
        uids = groups[lab_id]
        main = max(uids, key=lambda u: truth.footprint_px.get(u, 0))
        item = by_uid[main]
        conf = 0.93 - 0.25 * (len(uids) > 1) - 0.2 * (lab_id in split_of) - 0.15 * item.transparent
        conf += rng.normal(0, 0.03)
        seg_ids.append(new_id)
        seg_cls.append(item.semantic_class)
        seg_conf.append(float(np.clip(conf, 0.05, 0.99)))
        seg_uids.append(uids)
    out = lut[labels]
    if seg_ids:
        seg_px = np.bincount(out.ravel(), minlength=len(seg_ids) + 1)[1:].tolist()
    return Segmentation(
        instances=out,
        segment_ids=np.array(seg_ids, dtype=np.int64),
        segment_class=np.array(seg_cls, dtype=np.int64),
        segment_confidence=np.array(seg_conf, dtype=np.float32),
        segment_pixels=np.array(seg_px, dtype=np.int64),
        true_uids=seg_uids,
    )
