"""Sensors of the cell: RGB, depth and the perception's instance segmentation, rendered from the truth.

- RGB: per-item colour, texture (fuzz on plush, print stripes on boxes and books, gloss on film and
  bottles) and Lambertian shading from height-map normals, plus Gaussian sensor noise.
- Depth (uint16, mm along the optical axis, 0 = invalid): ``floor_distance - height`` with noise
  ``sigma = depth_sigma_mm * (z / floor_distance)^2``; pixels at depth discontinuities read invalid
  with ``edge_hole_probability``; transparent and dark items lose most of their depth.
- Instances (uint16, 0 = background): the visible items with realistic errors: eroded borders, tiny
  fragments dropped, adjacent segments merged and segments split in two, each at
  ``segmentation_error_rate``; the segments' confidence is lower where errors were made.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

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


def surface_normals(height: np.ndarray, metres_per_pixel: float) -> np.ndarray:
    """Unit normals (HxWx3, camera looks down -z) of a height map."""
    gx = cv2.Sobel(height, cv2.CV_32F, 1, 0, ksize=3) / (8.0 * metres_per_pixel)
    gy = cv2.Sobel(height, cv2.CV_32F, 0, 1, ksize=3) / (8.0 * metres_per_pixel)
    n = np.dstack([-gx, -gy, np.ones_like(gx)])
    return n / np.linalg.norm(n, axis=2, keepdims=True)


def _item_tables(items: list[Item]) -> tuple[dict[int, int], np.ndarray, np.ndarray]:
    index = {it.uid: i + 1 for i, it in enumerate(items)}  # row 0 is the floor/wall
    props = np.zeros((len(items) + 1, 9), dtype=np.float32)
    colours = np.zeros((len(items) + 1, 3), dtype=np.float32)
    for it in items:
        i = index[it.uid]
        colours[i] = it.colour
        props[i] = (it.texture, it.stripes, float(it.transparent), it.u, it.v, np.cos(it.theta),
                    np.sin(it.theta), float(it.semantic_class), it.seed % 97)
    return index, props, colours


def render_rgb(
    truth: ToteRender, items: list[Item], camera: CameraConfig, noise: NoiseConfig, rng: np.random.Generator,
    *, texture_field: np.ndarray,
) -> np.ndarray:
    """The colour image (HxWx3 uint8, RGB)."""
    index, props, colours = _item_tables(items)
    top = truth.top_uid
    lut = np.zeros(max(index, default=0) + 2, dtype=np.int32)
    for uid, i in index.items():
        lut[uid] = i
    row = lut[np.clip(top, 0, None)]
    row[top <= 0] = 0
    base = colours[row]
    base[top == 0] = _FLOOR_COLOUR
    base[top < 0] = _WALL_COLOUR
    base[(top < 0) & (truth.height < 0)] = _OUTSIDE_COLOUR
    p = props[row]
    h, w = top.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    along = (uu - p[..., 3]) * p[..., 5] + (vv - p[..., 4]) * p[..., 6]
    # Print and tape: stripes along the item's own axis, at a per-item phase.
    stripes = p[..., 1] * (np.sin(along * 0.35 + p[..., 8]) > 0.6)
    fuzz = p[..., 0] * texture_field
    shade_n = surface_normals(truth.height, camera.metres_per_pixel)
    lambert = np.clip(shade_n @ _LIGHT, 0, 1)
    glossy = (p[..., 7] == 2) | (p[..., 7] == 3) | (p[..., 2] > 0)  # film bags, bottles, transparent
    spec = np.where(glossy, np.clip(lambert, 0, 1) ** 40 * 0.8, 0.0)
    colour = base * (1.0 - stripes[..., None] * 0.55) + fuzz[..., None]
    transparent = p[..., 2] > 0
    colour[transparent] = 0.45 * colour[transparent] + 0.55 * _FLOOR_COLOUR  # the floor shows through
    img = colour * (0.35 + 0.75 * lambert[..., None]) + spec[..., None]
    img = img * 255.0 + rng.normal(0.0, noise.rgb_sigma, size=img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


def render_depth(
    truth: ToteRender, items: list[Item], camera: CameraConfig, noise: NoiseConfig, rng: np.random.Generator
) -> np.ndarray:
    """The depth image (HxW uint16, mm, 0 = invalid)."""
    z = camera.floor_distance_m - truth.height
    sigma = noise.depth_sigma_mm * 1e-3 * (z / camera.floor_distance_m) ** 2
    z = z + rng.standard_normal(z.shape).astype(np.float32) * sigma
    valid = np.ones(z.shape, dtype=bool)
    # Holes at depth discontinuities, where structured light or stereo loses the match.
    step = cv2.morphologyEx(truth.height, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
    edges = cv2.dilate((step > 0.012).astype(np.uint8), np.ones((2, 2), np.uint8)).astype(bool)
    valid &= ~(edges & (rng.random(z.shape) < noise.edge_hole_probability))
    for it in items:
        share = noise.transparent_missing if it.transparent else (noise.dark_missing if it.dark else 0.0)
        if share <= 0:
            continue
        on = truth.top_uid == it.uid
        if not on.any():
            continue
        # Missing data comes in blobs, not salt-and-pepper: threshold smooth noise at the wanted share.
        field = cv2.GaussianBlur(rng.random(z.shape).astype(np.float32), (0, 0), 4)
        cut = np.quantile(field[on], share)
        valid &= ~(on & (field <= cut))
    depth_mm = np.where(valid, np.round(z * 1000.0), 0)
    return np.clip(depth_mm, 0, 65535).astype(np.uint16)


def segment(
    truth: ToteRender, items: list[Item], noise: NoiseConfig, rng: np.random.Generator
) -> Segmentation:
    """The instance segmentation of the perception, with errors."""
    top = truth.top_uid
    by_uid = {it.uid: it for it in items}
    labels = np.where(top > 0, top, 0).astype(np.int32)
    groups: dict[int, list[int]] = {int(u): [int(u)] for u in np.unique(labels) if u > 0}
    # Merges: an item swallowed by a touching neighbour of the same class is a classic segmentation error.
    rate = noise.segmentation_error_rate
    if rate > 0 and len(groups) > 1:
        kernel = np.ones((5, 5), np.uint8)
        for uid in list(groups):
            if uid not in groups or rng.random() >= rate / 2:
                continue
            ring = cv2.dilate((labels == uid).astype(np.uint8), kernel).astype(bool) & (labels != uid) & (labels > 0)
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
