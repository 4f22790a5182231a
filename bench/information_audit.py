"""Information audit of the synthetic cell: where the information about a pick's outcome is.

On a fresh lake of the bundled item cell (simulate -> ingest -> features, as ``pickeval demo`` does),
split by tote (``--split block`` for blocks of half an hour), it prints on the same test picks, with
scene-bootstrap 95 % intervals:

- the engineered picker's score, XGBoost on the expert features, the ceiling (``sim_truth.p_success``);
- XGBoost on the features plus each hidden quantity of the target, and plus all of them, with the share
  of the gap between features and ceiling each closes (a diagnostic: hidden columns never enter a model);
- a pixel probe: a ridge regression on simple statistics of the local crops (colour, fine and mid
  texture energy, sheen, streak coherence, depth holes, a dark-mark offset) predicting each hidden
  property, as R^2 on the test picks beside the R^2 of the semantic class alone, as the share of the
  variance within classes it explains (what the pixels add to the class), and as the AUC of telling
  the upper from the lower half; and the same ridge on the camera's own pixels of the target (no
  crop, no resampling), which tells what the pixels hold from what a 96-px crop keeps of it;
- XGBoost on the features plus ``p_success_benign`` (what geometry and forces alone decide), and plus
  ``p_rider`` (items resting on the target riding along), alone and with the hidden properties: where
  the rest of the gap lies; and how much of ``p_rider`` the expert features recover (test R^2);
- a second pixel probe, a small CNN on the local crops (RGB, depth, the target's mask) plus the class,
  trained on the training picks for all properties at once (best epoch by validation R^2), and the
  same CNN on the camera's own 64-px patch at the pick point, where torch is installed
  (``pip install 'pickeval[deep]'``; ``--no-cnn`` skips both);
- a learning curve: the share of the gap the hidden properties close when XGBoost trains on a quarter,
  half and all of the training totes (the shares above are what it learns from this many picks);
- the outcome ratios, and the share of expected failures the hidden properties cause
  (``sum(p_success_benign - p_success) / sum(1 - p_success)``).

Targets (issue 10): ceiling >= 6 AUC points above the features; the hidden quantities together close
>= half of that gap; each property recoverable from crops (R^2 >= 0.3 or AUC >= 0.7).

    nice python bench/information_audit.py [--scenes 4100] [--out audit-out] [--reuse]
"""

from __future__ import annotations

import argparse
import itertools
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow.compute as pc
import xgboost as xgb
from rich.console import Console
from rich.table import Table

from pickeval.features import CROPS_SCHEMA, FeatureConfig, compute_features, decode_crop_row
from pickeval.features.depth import depth_to_mm
from pickeval.ingest import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.metrics import roc_auc_score, scene_bootstrap, scene_bootstrap_auc
from pickeval.models.contract import feature_matrix
from pickeval.models.shallow import ShallowConfig
from pickeval.schemas.classes import SEMANTIC_CLASSES
from pickeval.sim import fleet_configs, load_cell_config, simulate
from pickeval.splits import SplitRule, make_split, read_split

SPLIT = "audit-blocks"
HIDDEN: dict[str, tuple[str, ...]] = {
    "porosity": ("porosity",),
    "wrap": ("wrap",),
    "mass": ("mass_kg",),
    # The item-frame offset and its size; `com_pick_distance_m` is left out because lakes of cells
    # before the fix of its stamp took it after a drop had moved the item (it then leaked the outcome).
    "centre of mass": ("com_x_m", "com_y_m", "com_offset_m"),
    "compliance": ("compliance",),
    "fragility": ("fragility",),
    "fill": ("fill",),
}
PROBED = ("porosity", "wrap", "mass_kg", "com_offset_m", "compliance", "fragility", "fill")
LEARNING_CURVE = (0.25, 0.5, 1.0)  # shares of the training totes
LAKE_COLUMNS = ("porosity", "wrap", "mass_kg", "com_x_m", "com_y_m", "compliance", "fragility", "fill")


def build_lake(out: Path, *, scenes: int, reuse: bool) -> Lake:
    lake_path = out / "lake"
    if reuse and (lake_path / "manifest").is_dir():
        # Features of the current feature set, for picks whose rows carry an older one.
        compute_features(lake_path, FeatureConfig(crop_size=96, workers=2))
        return Lake(lake_path)
    if out.exists():
        shutil.rmtree(out)
    logs = out / "logs"
    configs = fleet_configs([load_cell_config("item-cell.toml")], cells=2)
    simulate(configs, logs, scenes=scenes, workers=2)
    report = ingest([logs], lake_path, options=IngestOptions(workers=2))
    failed = [r.message for r in report.results if r.status == "failed"]
    if failed:  # the logs stay for a rerun once the cause (e.g. a full disk) is fixed
        raise SystemExit("ingest failed; nothing audited:\n" + "\n".join(failed))
    shutil.rmtree(logs)  # the lake holds everything the audit reads
    compute_features(lake_path, FeatureConfig(crop_size=96, workers=2))
    return Lake(lake_path)


@dataclass
class Data:
    roles: dict[str, np.ndarray]  # role -> row indices
    pick_ids: list[str]
    scene_ids: np.ndarray
    tote_ids: np.ndarray
    label: np.ndarray
    features: np.ndarray
    feature_names: tuple[str, ...]
    picker: np.ndarray
    truth: dict[str, np.ndarray]


def load(lake: Lake) -> Data:
    matrix = feature_matrix(lake)
    index = {p: k for k, p in enumerate(matrix.pick_ids)}
    picks = lake.table("picks", columns=["pick_id", "scene_id", "tote_id", "label", "score"])
    truth = lake.table("sim_truth")
    split = read_split(lake, SPLIT)
    ids = [p for p in picks.column("pick_id").to_pylist() if p in index]
    rows = np.array([index[p] for p in ids])

    def by_pick(table: object, column: str) -> np.ndarray:
        t = table  # a pyarrow Table
        keys = t.column("pick_id").to_pylist()  # type: ignore[attr-defined]
        values = t.column(column).to_numpy(zero_copy_only=False)  # type: ignore[attr-defined]
        lookup = dict(zip(keys, values, strict=True))
        return np.array([lookup[p] for p in ids])

    roles = by_pick(split, "role")
    return Data(
        roles={r: np.flatnonzero(roles == r) for r in ("train", "validation", "test")},
        pick_ids=ids,
        scene_ids=by_pick(picks, "scene_id"),
        tote_ids=by_pick(picks, "tote_id"),
        label=by_pick(picks, "label").astype(bool),
        features=matrix.values[rows],
        feature_names=matrix.names,
        picker=by_pick(picks, "score").astype(np.float64),
        truth=with_com_offset(
            {
                c: by_pick(truth, c).astype(np.float64)
                for c in (*LAKE_COLUMNS, "p_success", "p_success_benign", "p_rider", "target_class")
            }
        ),
    )


def with_com_offset(truth: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``truth`` and the size of the centre of mass's offset from the footprint centre."""
    return {**truth, "com_offset_m": np.hypot(truth["com_x_m"], truth["com_y_m"])}


def r_squared(y: np.ndarray, guess: np.ndarray) -> float:
    """The share of the variance of ``y`` that ``guess`` explains (1 - residual / total sum of squares)."""
    return 1.0 - float(((y - guess) ** 2).sum() / ((y - y.mean()) ** 2).sum())


def class_means(y: np.ndarray, classes: np.ndarray, train: np.ndarray) -> np.ndarray:
    """The mean of ``y`` over the training rows of each class (the overall mean for a class without)."""
    known = train[np.isfinite(y[train])]
    overall = float(y[known].mean())
    out = np.full(int(classes.max()) + 1, overall)
    for k in np.unique(classes[known]):
        out[k] = y[known][classes[known] == k].mean()
    return out


def within_class_r2(y: np.ndarray, guess: np.ndarray, class_mean: np.ndarray) -> float:
    """The share of ``y``'s variance around its class means that ``guess`` explains: what a probe
    reads of a property beyond what the class already says (0: no more than the class)."""
    return 1.0 - float(((y - guess) ** 2).sum() / ((y - class_mean) ** 2).sum())


def upper_half_auc(y: np.ndarray, guess: np.ndarray, median: float) -> float:
    """AUC of ``guess`` telling values of ``y`` above the training median from the rest."""
    high = y > median
    return roc_auc_score(high, guess) if 0 < high.sum() < high.size else float("nan")


def xgb_test_predictions(
    data: Data,
    x: np.ndarray,
    target: np.ndarray,
    params: dict[str, object],
    *,
    train: np.ndarray | None = None,
) -> np.ndarray:
    """XGBoost of ``target`` on ``x``: trained on the training picks (or the rows ``train``), stopped
    early on the validation picks, predicting the test picks."""
    tr = data.roles["train"] if train is None else train
    va, te = data.roles["validation"], data.roles["test"]
    booster = xgb.train(
        params,
        xgb.DMatrix(x[tr], label=target[tr], missing=np.nan),
        num_boost_round=2000,
        evals=[(xgb.DMatrix(x[va], label=target[va], missing=np.nan), "validation")],
        early_stopping_rounds=100,
        verbose_eval=False,
    )
    out: np.ndarray = booster.predict(
        xgb.DMatrix(x[te], missing=np.nan), iteration_range=(0, booster.best_iteration + 1)
    )
    return out


def xgb_test_scores(data: Data, extra: list[np.ndarray], *, train: np.ndarray | None = None) -> np.ndarray:
    """The shallow model's classifier on the features and ``extra`` columns, trained on the training
    picks (or the rows ``train``): test-pick scores."""
    x = np.column_stack([data.features, *extra]) if extra else data.features
    y = data.label.astype(np.float32)
    rows = data.roles["train"] if train is None else train
    params = ShallowConfig().xgb_params(float((1 - y[rows]).sum() / y[rows].sum()))
    return xgb_test_predictions(data, x, y, params, train=rows)


def training_totes(data: Data, share: float) -> np.ndarray:
    """The training rows of a random ``share`` of the training totes (fixed seed, nested: a smaller
    share's totes are part of every larger one's), so a learning curve keeps each tote's picks together."""
    rows = data.roles["train"]
    totes = np.unique(data.tote_ids[rows])
    order = np.random.default_rng(0).permutation(totes)
    keep = set(order[: max(1, round(share * len(totes)))].tolist())
    chosen: np.ndarray = rows[np.array([t in keep for t in data.tote_ids[rows]])]
    return chosen


def xgb_test_r2(data: Data, target: np.ndarray) -> float:
    """Test R^2 of an XGBoost regression of ``target`` on the expert features (trained on train)."""
    params: dict[str, object] = {"objective": "reg:squarederror", "max_depth": 4, "eta": 0.05, "nthread": 2}
    guess = xgb_test_predictions(data, data.features, target, params)
    return r_squared(target[data.roles["test"]], guess)


N_STATISTICS = 15


def target_statistics(
    rgb: np.ndarray,
    depth: np.ndarray,
    target: np.ndarray,
    pick_vu: tuple[float, float],
    *,
    side: float,
    scale_px: float,
) -> np.ndarray:
    """Simple statistics of the target's pixels in an image (a crop or the camera's own): colour, fine
    and mid texture energy, sheen, streak coherence, depth holes, a dark-mark offset, the target's
    extent and offset from the pick (in units of the image's ``side``), and the log of ``scale_px``,
    the image's side in camera pixels (it follows the target's size)."""
    cv_, cu = pick_vu
    rgb = rgb.astype(np.float32)
    grey = rgb.mean(axis=2)
    fine = np.abs(grey - cv2.blur(grey, (3, 3)))
    mid = np.abs(cv2.blur(grey, (3, 3)) - cv2.blur(grey, (9, 9)))
    gx, gy = cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1)
    jxx, jyy, jxy = (float((g * target).sum()) for g in (gx * gx, gy * gy, gx * gy))
    coherence = np.hypot(jxx - jyy, 2 * jxy) / max(jxx + jyy, 1e-6)
    g = grey[target]
    dark = target & (grey <= np.quantile(g, 0.05))
    dv, du = np.argwhere(dark).mean(axis=0) if dark.any() else (cv_, cu)
    valid = depth[target] > 0
    heights = depth[target][valid].astype(np.float64)
    extent = float(target.sum()) / (side * side)
    return np.array(
        (
            *(rgb[target].mean(axis=0) / 255.0),
            g.std() / 255.0,
            fine[target].mean() / 255.0,
            mid[target].mean() / 255.0,
            (np.quantile(g, 0.98) - np.median(g)) / 255.0,
            float((g > 235).mean()),
            coherence,
            valid.mean(),
            heights.std() if heights.size > 3 else np.nan,
            np.hypot(dv - cv_, du - cu) / side,
            extent,
            np.hypot(*(np.argwhere(target).mean(axis=0) - (cv_, cu))) / side,
            np.log(scale_px),
        )
    )


def crop_inputs(
    lake: Lake, pick_ids: list[str], *, tensors: bool
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """What each pick's local crop (the 96-px crop a pixel model reads) shows, from one reading of
    the crops: :func:`target_statistics` of the target's pixels, and (``tensors``) the crop as the 5
    ``CNN_SIZE``-px channels of the CNN probe (RGB / 255, :func:`relative_depth`, the target's mask),
    with whether the pick has a crop."""
    crops = lake.table("crops", schema=CROPS_SCHEMA, filter=pc.field("variant") == "local")
    rows = {r["pick_id"]: r for r in crops.to_pylist()}
    stats = np.full((len(pick_ids), N_STATISTICS), np.nan)
    out = np.zeros((len(pick_ids), 5, CNN_SIZE, CNN_SIZE), np.float32) if tensors else None
    found = np.zeros(len(pick_ids), bool)
    size = (CNN_SIZE, CNN_SIZE)
    for k, pick in enumerate(pick_ids):
        row = rows.get(pick)
        crop = decode_crop_row(row) if row is not None else None
        if crop is None or crop.rgb is None or crop.depth is None:
            continue
        cv_, cu = np.argwhere(crop.pick_location > 0).mean(axis=0)
        target = crop.semantic == crop.semantic[int(cv_), int(cu)]
        found[k] = True
        if out is not None:
            rgb = cv2.resize(crop.rgb, size, interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
            out[k, :3] = rgb.transpose(2, 0, 1)
            depth = relative_depth(crop.depth, target)
            out[k, 3] = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST)
            out[k, 4] = cv2.resize(target.astype(np.float32), size, interpolation=cv2.INTER_NEAREST)
        if target.sum() >= 20:
            side = crop.semantic.shape[0]
            stats[k] = target_statistics(
                crop.rgb, crop.depth, target, (cv_, cu), side=side, scale_px=crop.window.side
            )
    return stats, out, found


def relative_depth(depth: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Depth in 5-cm units around the median of the target's valid depth (holes 0), ``float32``."""
    depth = depth.astype(np.float32)
    valid = depth > 0
    reference = float(np.median(depth[valid & target])) if (valid & target).any() else 0.0
    return np.where(valid, (depth - reference) / 50.0, 0.0).astype(np.float32)


def native_inputs(
    lake: Lake, pick_ids: list[str], *, tensors: bool
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """What the camera's own images (no crop, no resampling) show of each pick's target, before a
    crop of a fixed size blurs fine texture away: :func:`target_statistics` of the target's pixels, and
    (``tensors``) the ``CNN_SIZE``-px patch centred on the pick point in the channels of
    :func:`crop_inputs` (zero beyond the image), with whether the pick has them."""
    picks = lake.table("picks", columns=["pick_id", "scene_id", "target_instance_id", "pixel_u", "pixel_v"])
    row_of = {p: k for k, p in enumerate(pick_ids)}
    by_scene: dict[str, list[tuple[int, int, float, float]]] = {}
    for pick, scene, target, u, v in zip(*(picks[c].to_pylist() for c in picks.column_names), strict=True):
        if pick in row_of and target is not None:
            by_scene.setdefault(scene, []).append((row_of[pick], int(target), float(u), float(v)))
    stats = np.full((len(pick_ids), N_STATISTICS), np.nan)
    patches = np.zeros((len(pick_ids), 5, CNN_SIZE, CNN_SIZE), np.float32) if tensors else None
    found = np.zeros(len(pick_ids), bool)
    images = lake.scene_images()
    scenes = sorted(by_scene)
    for start in range(0, len(scenes), 32):
        loaded = images.load(scenes[start : start + 32])
        for scene_id, scene in loaded.items():
            if scene.rgb is None or scene.depth is None or scene.instances is None:
                continue
            depth_mm = depth_to_mm(scene.depth)
            for k, target_id, u, v in by_scene[scene_id]:
                on_target = scene.instances == target_id
                ys, xs = np.nonzero(on_target)
                if ys.size < 20:
                    continue
                y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
                box = (slice(y0, y1), slice(x0, x1))
                side = float(max(y1 - y0, x1 - x0))
                stats[k] = target_statistics(
                    scene.rgb[box], depth_mm[box], on_target[box], (v - y0, u - x0), side=side, scale_px=side
                )
                if patches is not None:
                    patches[k] = pick_patch(scene.rgb, depth_mm, on_target, u, v)
                found[k] = True
    return stats, patches, found


def pick_patch(rgb: np.ndarray, depth_mm: np.ndarray, target: np.ndarray, u: float, v: float) -> np.ndarray:
    """The ``CNN_SIZE``-px window of the camera's images centred on pixel ``(u, v)``, as 5 channels:
    RGB / 255, depth in 5-cm units around the target's median there (holes 0), the target's mask."""
    half = CNN_SIZE // 2
    height, width = target.shape
    cu, cv_ = round(u), round(v)
    x0, y0 = max(cu - half, 0), max(cv_ - half, 0)
    x1, y1 = min(cu + half, width), min(cv_ + half, height)
    out = np.zeros((5, CNN_SIZE, CNN_SIZE), np.float32)
    if x1 <= x0 or y1 <= y0:
        return out
    into = (slice(y0 - (cv_ - half), y1 - (cv_ - half)), slice(x0 - (cu - half), x1 - (cu - half)))
    window = (slice(y0, y1), slice(x0, x1))
    mask = target[window]
    out[:3][(slice(None), *into)] = rgb[window].transpose(2, 0, 1) / 255.0
    out[3][into] = relative_depth(depth_mm[window], mask)
    out[4][into] = mask
    return out


def _torch_available() -> bool:
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def ridge_r2(x: np.ndarray, y: np.ndarray, train: np.ndarray, test: np.ndarray) -> tuple[float, np.ndarray]:
    """R^2 on ``test`` of a ridge regression fit on ``train`` (rows with a target and no missing input)."""
    ok = np.isfinite(y) & np.isfinite(x).all(axis=1)
    tr, te = train[ok[train]], test[ok[test]]
    mean, std = x[tr].mean(axis=0), x[tr].std(axis=0) + 1e-9
    z = np.column_stack([(x - mean) / std, np.ones(len(x))])
    coef = np.linalg.solve(z[tr].T @ z[tr] + 1.0 * np.eye(z.shape[1]), z[tr].T @ y[tr])
    pred = z[te] @ coef
    return r_squared(y[te], pred), pred


CNN_SIZE = 64  # px: the probe's input side (crops are resized to it)


def cnn_probe(
    images: np.ndarray,
    classes: np.ndarray,
    targets: np.ndarray,
    roles: dict[str, np.ndarray],
    *,
    epochs: int = 12,
) -> np.ndarray:
    """Test-pick predictions (one column per target, in the targets' units) of a small CNN on
    ``images`` and the one-hot ``classes``, trained on the training role for every target at once
    (NaN targets masked out), the epoch kept that has the best mean R^2 on the validation role."""
    import torch
    from torch import nn

    torch.manual_seed(0)
    tr, va, te = roles["train"], roles["validation"], roles["test"]
    mean, std = np.nanmean(targets[tr], axis=0), np.nanstd(targets[tr], axis=0) + 1e-9
    z = (targets - mean) / std

    class Probe(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            widths = (5, 32, 64, 96, 128)
            layers: list[nn.Module] = []
            for a, b in itertools.pairwise(widths):
                layers += [nn.Conv2d(a, b, 3, padding=1), nn.BatchNorm2d(b), nn.ReLU(), nn.MaxPool2d(2)]
            self.body = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1), nn.Flatten())
            self.head = nn.Sequential(
                nn.Linear(128 + classes.shape[1], 128), nn.ReLU(), nn.Linear(128, z.shape[1])
            )

        def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
            out: torch.Tensor = self.head(torch.cat([self.body(x), c], dim=1))
            return out

    net = Probe()
    optimiser = torch.optim.AdamW(net.parameters(), lr=2e-3, weight_decay=1e-4)
    x_all, c_all = torch.from_numpy(images), torch.from_numpy(classes.astype(np.float32))
    z_all = torch.from_numpy(np.nan_to_num(z).astype(np.float32))
    known = torch.from_numpy(np.isfinite(z).astype(np.float32))

    def predict(rows: np.ndarray) -> np.ndarray:
        net.eval()
        with torch.no_grad():
            parts = [
                net(x_all[rows[i : i + 256]], c_all[rows[i : i + 256]]) for i in range(0, len(rows), 256)
            ]
        return torch.cat(parts).numpy()

    best, best_r2 = predict(te), -np.inf
    generator = np.random.default_rng(0)
    for _ in range(epochs):
        net.train()
        order = generator.permutation(tr)
        for start in range(0, len(order), 64):
            rows = torch.from_numpy(order[start : start + 64])
            x = x_all[rows]
            if generator.random() < 0.5:  # the crops' orientation carries no property
                x = x.flip(3)
            loss = (((net(x, c_all[rows]) - z_all[rows]) ** 2) * known[rows]).sum() / known[rows].sum()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
        val = predict(va)
        r2 = np.nanmean(
            [
                1 - np.nansum((z[va, j] - val[:, j]) ** 2) / np.nansum((z[va, j] - np.nanmean(z[va, j])) ** 2)
                for j in range(z.shape[1])
            ]
        )
        if r2 > best_r2:
            best, best_r2 = predict(te), r2
    return np.asarray(best * std + mean)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", type=int, default=4100, help="scenes per cell (two cells)")
    parser.add_argument("--out", type=Path, default=Path("audit-out"))
    parser.add_argument("--reuse", action="store_true", help="reuse the lake of an earlier run in --out")
    parser.add_argument(
        "--split",
        choices=("tote", "block"),
        default="tote",
        help="group the split's roles by tote (default) or by time blocks",
    )
    parser.add_argument("--block-minutes", type=float, default=30.0, help="time blocks of --split block")
    parser.add_argument("--no-cnn", action="store_true", help="skip the CNN pixel probes")
    args = parser.parse_args()
    rule = SplitRule(
        strategy=args.split, block_minutes=args.block_minutes, train=0.5, validation=0.15, test=0.35
    )
    console = Console()
    lake = build_lake(args.out, scenes=args.scenes, reuse=args.reuse)
    make_split(lake, name=SPLIT, rule=rule)
    data = load(lake)
    test = data.roles["test"]
    y, groups = data.label[test], data.scene_ids[test]

    def auc_row(name: str, scores: np.ndarray) -> tuple[str, float, str]:
        ci = scene_bootstrap_auc(y, scores, groups=groups, n_replicates=500, seed=0)
        return name, roc_auc_score(y, scores), f"[{ci.low:.3f}, {ci.high:.3f}]"

    def add(row: tuple[str, float, str], closed: str) -> float:
        table.add_row(row[0], f"{row[1]:.3f}", row[2], closed, "")
        return row[1]

    def add_closing(name: str, scores: np.ndarray) -> None:
        """A row of features + hidden columns, with the share of the gap it closes and the share's
        interval from a bootstrap over totes (picks of a tote are correlated)."""
        row = auc_row(name, scores)
        stacked = np.column_stack([features, scores, ceiling])

        def share(labels: np.ndarray, s: np.ndarray) -> float:
            low, mid, high = (roc_auc_score(labels, s[:, k]) for k in range(3))
            return (mid - low) / (high - low) if high > low else float("nan")

        ci = scene_bootstrap(share, y, stacked, groups=totes, n_replicates=300, seed=0)
        share_text = f"{(row[1] - base) / (top - base):.0%}"
        table.add_row(row[0], f"{row[1]:.3f}", row[2], share_text, f"[{ci.low:.0%}, {ci.high:.0%}]")

    features = xgb_test_scores(data, [])
    ceiling = data.truth["p_success"][test]
    base, top = roc_auc_score(y, features), roc_auc_score(y, ceiling)
    grouping = "by tote" if args.split == "tote" else f"{args.block_minutes:g}-min blocks"
    title = f"information audit: {len(test)} test picks of {len(data.label)} (split {grouping})"
    table = Table(title=title)
    totes = data.tote_ids[test]
    headers: tuple[str, ...] = ("ranking on the test picks", "AUC", "95% scene bootstrap")
    for col in (*headers, "share of gap closed", "95% tote bootstrap"):
        table.add_column(col, justify="left" if col.startswith("ranking") else "right")
    for name, scores in (
        ("engineered picker score", data.picker[test]),
        ("XGBoost on expert features", features),
    ):
        add(auc_row(name, scores), "")
    all_extra: list[np.ndarray] = []
    for name, columns in HIDDEN.items():
        extra = [data.truth[c] for c in columns]
        all_extra += extra
        add_closing(f"  + {name}", xgb_test_scores(data, extra))
    add_closing("  + all hidden properties", xgb_test_scores(data, all_extra))
    # Where the rest of the gap lies: p_success had the hidden properties done no harm is what the
    # geometry and the forces alone decide (cups on neighbours, items resting on the target, seal on
    # the surface as it lies). With it and the hidden properties, a model knows what the physics knows
    # but each attempt's own draw.
    geometry = [data.truth["p_success_benign"]]
    add_closing("  + p_success_benign (geometry alone)", xgb_test_scores(data, geometry))
    add_closing("  + p_success_benign + all hidden", xgb_test_scores(data, [*geometry, *all_extra]))
    # Items resting on the target ride along (multipick) by how much of their own footprint rests on
    # it: the contact lies under the rider, so a top-down view sees it only in part.
    rider = [data.truth["p_rider"]]
    add_closing("  + p_rider (items resting on the target)", xgb_test_scores(data, rider))
    add_closing("  + p_rider + all hidden", xgb_test_scores(data, [*rider, *all_extra]))
    add(auc_row("ceiling: sim_truth.p_success", ceiling), "100%")
    console.print(table)
    console.print(f"gap between features and ceiling: {100 * (top - base):.1f} AUC points (target >= 6)")
    console.print(
        f"what the expert features see of the riders: test R^2 of p_rider from them "
        f"{xgb_test_r2(data, data.truth['p_rider']):.2f}"
    )
    # The shares above are what XGBoost learns from this many training picks, not what the columns
    # hold: a learning curve over nested subsets of the training totes shows which way they move.
    curve = Table(title="learning curve: the share closed by all hidden properties, by training size")
    for col in ("training totes", "training picks", "failures", "features AUC", "+ hidden AUC", "share"):
        curve.add_column(col, justify="right")
    n_totes = len(np.unique(data.tote_ids[data.roles["train"]]))
    for fraction in LEARNING_CURVE:
        rows = training_totes(data, fraction)
        low = roc_auc_score(y, xgb_test_scores(data, [], train=rows))
        high = roc_auc_score(y, xgb_test_scores(data, all_extra, train=rows))
        curve.add_row(
            f"{round(fraction * n_totes)}",
            str(len(rows)),
            str(int((~data.label[rows]).sum())),
            f"{low:.3f}",
            f"{high:.3f}",
            f"{(high - low) / (top - low):.0%}",
        )
    console.print(curve)

    want_cnn = not args.no_cnn and _torch_available()
    stats, images, found = crop_inputs(lake, data.pick_ids, tensors=want_cnn)
    classes = np.eye(len(SEMANTIC_CLASSES))[data.truth["target_class"].astype(int)]
    train = np.concatenate([data.roles["train"], data.roles["validation"]])
    targets = np.column_stack([np.log(data.truth[n]) if n == "mass_kg" else data.truth[n] for n in PROBED])
    if not args.no_cnn and not want_cnn:
        console.print("CNN probes skipped: they need torch (pip install 'pickeval[deep]')")
    native, patches, native_found = native_inputs(lake, data.pick_ids, tensors=want_cnn)
    cnn: np.ndarray | None = None
    native_cnn: np.ndarray | None = None
    if images is not None and patches is not None:  # the same CNN on the crops and on the camera's pixels
        cnn = cnn_probe(images, classes, np.where(found[:, None], targets, np.nan), data.roles)
        native_cnn = cnn_probe(patches, classes, np.where(native_found[:, None], targets, np.nan), data.roles)
    cls = data.truth["target_class"].astype(int)
    for title, statistics, model in (
        ("pixel probes on the 96-px local crops (+ class) -> hidden property, test picks", stats, cnn),
        (
            f"probes on the camera's own pixels (+ class): ridge on the target, CNN on the {CNN_SIZE}-px "
            "patch at the pick; test picks",
            native,
            native_cnn,
        ),
    ):
        probe = Table(title=title)
        headers = ("property", "n", "R^2 class only", "R^2 ridge", "within class", "AUC upper half")
        headers += ("R^2 CNN", "within class, CNN", "AUC upper half, CNN") if model is not None else ()
        for col in headers:
            probe.add_column(col, justify="left" if col == "property" else "right")
        for j, name in enumerate(PROBED):
            target = targets[:, j]
            means = class_means(target, cls, train)
            r2_class, _ = ridge_r2(classes, target, train, test)
            x = np.column_stack([statistics, classes])
            r2, pred = ridge_r2(x, target, train, test)
            ok = test[np.isfinite(target[test]) & np.isfinite(x[test]).all(axis=1)]
            median = np.median(target[train][np.isfinite(target[train])])
            label = "log mass" if name == "mass_kg" else name
            cells = [label, str(ok.size), f"{r2_class:.2f}", f"{r2:.2f}"]
            cells += [f"{within_class_r2(target[ok], pred, means[cls[ok]]):.2f}"]
            cells += [f"{upper_half_auc(target[ok], pred, median):.2f}"]
            if model is not None:
                known = test[np.isfinite(target[test])]
                guess = model[:, j][np.isfinite(target[test])]
                cells += [f"{r_squared(target[known], guess):.2f}"]
                cells += [f"{within_class_r2(target[known], guess, means[cls[known]]):.2f}"]
                cells += [f"{upper_half_auc(target[known], guess, median):.2f}"]
            probe.add_row(*cells)
        console.print(probe)

    p, benign = data.truth["p_success"], data.truth["p_success_benign"]
    failures = int((~data.label).sum())
    console.print(
        f"outcomes: {int(data.label.sum())} successes : {failures} failures "
        f"({data.label.sum() / max(failures, 1):.1f}:1, target about 11:1); expected failures caused by the "
        f"target's hidden properties: {np.nansum(benign - p) / np.sum(1 - p):.0%} (target >= 33%)"
    )
    # The two targets bound each other: failures geometry alone decides (1 - p_success_benign) stay
    # whatever the hidden properties do, so with the hidden properties causing a third of all failures
    # the failures are at least 1.5 times those, and success : failure at most what follows.
    geometric = float(np.nanmean(1 - benign))
    bound = (1 - 1.5 * geometric) / (1.5 * geometric)
    console.print(
        f"failures geometry alone decides: {geometric:.1%} of picks; with the hidden properties causing a "
        f"third of the failures, success : failure is at most {bound:.1f}:1"
    )


if __name__ == "__main__":
    main()
