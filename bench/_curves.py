"""The arithmetic of `learning_curves.py`: nested subsets of training totes, log-linear slopes with a
scene-bootstrap interval, where two curves cross, and the table and figure.

Pure functions of arrays and stored rows; the driver (`learning_curves.py`) trains and evaluates.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics.bootstrap import scene_bootstrap
from pickeval.metrics.ranking import roc_auc_score

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    from numpy.typing import NDArray

KINDS = ("shallow", "deep", "fused")


def tote_order(tote_keys: Sequence[str], *, salt: str) -> list[str]:
    """The distinct tote keys in a fixed order (a salted hash of each key): a prefix of it is a
    subset, so the subsets of every size are nested, and the order depends on no outcome."""

    def rank(key: str) -> bytes:
        return hashlib.blake2b(f"{salt}|{key}".encode(), digest_size=8).digest()

    return sorted(set(tote_keys), key=lambda k: (rank(k), k))


def nested_subsets(
    pick_ids: Sequence[str], tote_keys: Sequence[str], sizes: Sequence[int], *, salt: str
) -> dict[int, list[str]]:
    """Per size, the training picks of the shortest prefix of `tote_order` holding at least ``size``
    picks (whole totes: a tote's picks never straddle sizes). `ValueError` when the picks are fewer."""
    by_tote: dict[str, list[str]] = {}
    for pick, tote in zip(pick_ids, tote_keys, strict=True):
        by_tote.setdefault(tote, []).append(pick)
    order = tote_order(tote_keys, salt=salt)
    out: dict[int, list[str]] = {}
    for size in sorted(set(sizes)):
        chosen: list[str] = []
        for tote in order:
            if len(chosen) >= size:
                break
            chosen.extend(by_tote[tote])
        if len(chosen) < size:
            msg = f"{size} training picks asked, the split's train role holds {len(pick_ids)}"
            raise ValueError(msg)
        out[size] = sorted(chosen)
    return out


@dataclass(frozen=True)
class Point:
    """One trained model of the curve, its numbers read back from the stored evaluation rows."""

    kind: str
    size: int  # the size asked for
    n_train: int  # the picks it was fitted on (whole totes: at least ``size``)
    n_train_failures: int
    model_id: str
    auc: float  # DeLong's AUC (the plain AUC)
    low: float  # the scene-bootstrap 95 % interval
    high: float
    p_vs_shallow: float | None  # DeLong's paired p against the shallow model of the same size
    train_cpu_s: float  # the training command's CPU seconds (finetuning alone for deep and fused)
    pretrain_cpu_s: float | None  # the in-domain pretraining the size's deep and fused models share
    wall_s: float  # the training command's wall seconds (pretraining included for deep and fused)


@dataclass(frozen=True)
class Fit:
    """AUC = intercept + slope * log10(training picks), by least squares through a kind's points, with
    the scene-bootstrap interval of the slope and of the AUC the line predicts at ``at``."""

    kind: str
    slope: float
    slope_low: float
    slope_high: float
    intercept: float
    at: int
    predicted: float
    predicted_low: float
    predicted_high: float


def _line(x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[float, float]:
    """(intercept, slope) of the least-squares line of ``y`` on ``x``."""
    slope, intercept = np.polyfit(x, y, 1)
    return float(intercept), float(slope)


def _aucs(y: NDArray[np.generic], s: NDArray[np.generic]) -> NDArray[np.float64]:
    if not y.any() or y.all():
        return np.full(s.shape[1], np.nan)
    return np.array([roc_auc_score(y, s[:, j]) for j in range(s.shape[1])])


def fit_slopes(
    labels: NDArray[np.bool_],
    scenes: Sequence[str],
    curves: Mapping[str, tuple[Sequence[int], NDArray[np.float64]]],
    *,
    at: int,
    n_replicates: int,
    seed: int,
) -> dict[str, Fit]:
    """Per kind with two sizes or more (``curves``: kind -> (training picks, scores with a column per
    size)), the log-linear fit and its interval; every kind's replicates resample the same scenes."""
    fits: dict[str, Fit] = {}
    for kind, (sizes, scores) in curves.items():
        if len(sizes) < 2:
            continue
        x = np.log10(np.asarray(sizes, dtype=np.float64))

        def slope(y: NDArray[np.generic], s: NDArray[np.generic], x: NDArray[np.float64] = x) -> float:
            return _line(x, _aucs(y, s))[1]

        def predicted(y: NDArray[np.generic], s: NDArray[np.generic], x: NDArray[np.float64] = x) -> float:
            intercept, b = _line(x, _aucs(y, s))
            return intercept + b * math.log10(at)

        boot = {
            name: scene_bootstrap(
                f, labels, scores, groups=list(scenes), n_replicates=n_replicates, seed=seed
            )
            for name, f in (("slope", slope), ("predicted", predicted))
        }
        intercept, b = _line(x, _aucs(labels, scores))
        fits[kind] = Fit(
            kind,
            b,
            boot["slope"].low,
            boot["slope"].high,
            intercept,
            at,
            intercept + b * math.log10(at),
            boot["predicted"].low,
            boot["predicted"].high,
        )
    return fits


def crossing_lines(points: Sequence[Point], fits: Mapping[str, Fit]) -> list[str]:
    """Per kind against the shallow model: where the measured curves cross (the sign of the AUC
    difference changes between two sizes both were trained at), or that they do not; and where the
    fitted lines would cross, as an extrapolation."""
    by = {(p.kind, p.size): p for p in points}
    lines = []
    for kind in ("deep", "fused"):
        common = sorted(s for k, s in by if k == kind and ("shallow", s) in by)
        if not common:
            continue
        diffs = [(s, by[(kind, s)].auc - by[("shallow", s)].auc) for s in common]
        said = ", ".join(f"{d:+.3f} at {by[(kind, s)].n_train:,}" for s, d in diffs)
        crossed = next(
            ((a, da, b, db) for (a, da), (b, db) in itertools.pairwise(diffs) if (da < 0) != (db < 0)),
            None,
        )
        lo, hi = by[(kind, common[0])].n_train, by[(kind, common[-1])].n_train
        if len(common) == 1:
            where = "measured at one size only, so no crossing can be located"
        elif crossed is not None:
            a, da, b, db = crossed
            xa, xb = math.log10(by[(kind, a)].n_train), math.log10(by[(kind, b)].n_train)
            at = 10 ** (xa + (xb - xa) * da / (da - db))
            where = f"they cross near {at:,.0f} training picks (log-linear between the two sizes)"
        else:
            side = "above" if diffs[0][1] > 0 else "below"
            where = f"they do not cross within {lo:,}-{hi:,} training picks ({kind} stays {side})"
        lines.append(f"{kind} - shallow, test AUC: {said}; {where}.")
        if kind in fits and "shallow" in fits:
            lines.append(_extrapolated_crossing(kind, fits[kind], fits["shallow"], (lo, hi)))
    return lines


def _extrapolated_crossing(kind: str, model: Fit, shallow: Fit, measured: tuple[int, int]) -> str:
    """Where the two fitted lines meet, said against the measured range (an extrapolation)."""
    gap = model.intercept - shallow.intercept
    rate = model.slope - shallow.slope
    head = (
        f"Extrapolation (fitted lines, not measured): {kind}'s slope {model.slope:+.3f} against "
        f"shallow's {shallow.slope:+.3f} AUC per tenfold"
    )
    if rate == 0:
        return f"{head}: parallel, no crossing."
    at = 10 ** (-gap / rate)
    if at < measured[0]:
        place = f"the lines meet only below the measured range (at {at:,.3g} picks): they part as data grow"
    elif at <= measured[1]:
        place = f"the lines meet within the measured range, at {at:,.0f} picks"
    else:
        place = f"the lines would meet at {at:,.3g} training picks, beyond the measured range"
    apart = model.slope_low > shallow.slope_high or model.slope_high < shallow.slope_low
    caveat = (
        "" if apart else "; the slopes' 95 % intervals overlap, so no crossing is predicted with confidence"
    )
    return f"{head}: {place}{caveat}."


def markdown_table(points: Sequence[Point], ceiling: tuple[float, float, float], picker: float) -> str:
    """The table: a row per trained model, the ceiling beside every row."""
    head = (
        "| kind | training picks (failures) | test AUC | 95 % interval | DeLong p vs shallow | "
        "training CPU s | pretraining CPU s | wall s | ceiling AUC (95 %) |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    c = f"{ceiling[0]:.3f} ({ceiling[1]:.3f}-{ceiling[2]:.3f})"
    rows = []
    for p in sorted(points, key=lambda q: (KINDS.index(q.kind), q.n_train)):
        pv = "-" if p.p_vs_shallow is None else f"{p.p_vs_shallow:.3g}"
        pre = "-" if p.pretrain_cpu_s is None else f"{p.pretrain_cpu_s:.0f}"
        rows.append(
            f"| {p.kind} | {p.n_train:,} ({p.n_train_failures}) | {p.auc:.3f} | {p.low:.3f}-{p.high:.3f} | "
            f"{pv} | {p.train_cpu_s:.0f} | {pre} | {p.wall_s:.0f} | {c} |"
        )
    rows.append(f"| engineered picker | - | {picker:.3f} | - | - | - | - | - | {c} |")
    return head + "\n".join(rows) + "\n"


def fit_lines(fits: Mapping[str, Fit], ceiling: float) -> list[str]:
    """What each slope predicts at ``Fit.at`` picks, plainly an extrapolation, bounded by the ceiling."""
    lines = []
    for f in fits.values():
        bound = (
            f"; above the ceiling ({ceiling:.3f}), which no model can pass: the line cannot hold that far"
            if f.predicted > ceiling
            else ""
        )
        lines.append(
            f"{f.kind}: slope {f.slope:+.3f} AUC per tenfold training picks (95 % {f.slope_low:+.3f} to "
            f"{f.slope_high:+.3f}); extrapolated to {f.at:,} picks (not measured): {f.predicted:.3f} "
            f"(95 % {f.predicted_low:.3f} to {f.predicted_high:.3f}){bound}"
        )
    return lines


def cost_lines(points: Sequence[Point], sizes: Sequence[int], *, train_share: float) -> list[str]:
    """Per kind, the sizes of ``sizes`` it was not trained at and their CPU time at its measured rate
    (training CPU seconds per training pick at its largest point; a pretraining's, measured, added)."""
    lines = []
    for kind in KINDS:
        mine = [p for p in points if p.kind == kind]
        if not mine:
            continue
        done = {p.size for p in mine}
        left = [s for s in sizes if s not in done and s > max(done)]
        if not left:
            continue
        top = max(mine, key=lambda p: p.n_train)
        rate = top.train_cpu_s / top.n_train
        pre = top.pretrain_cpu_s or 0.0
        said = ", ".join(f"{s:,} picks about {_duration(rate * s + pre)} of CPU" for s in left)
        extra = f" plus its pretraining's {pre:.0f} CPU s" if pre else ""
        lines.append(
            f"{kind}: not run at {', '.join(f'{s:,}' for s in left)}; at the measured "
            f"{rate:.3g} CPU s per training pick{extra}: {said} (a lake of about "
            f"{max(left) / train_share:,.0f} picks needed)"
        )
    return lines


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def draw(
    points: Sequence[Point], ceiling: tuple[float, float, float], picker: float, out: Path
) -> list[Path]:
    """Test AUC with its interval against training picks (log x), a line per kind, the ceiling and the
    picker beside; saved as PNG and SVG next to ``out``."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    figure = Figure(figsize=(5.5, 3.8))
    ax = figure.add_subplot()
    xs = [p.n_train for p in points]
    span = (min(xs) / 1.3, max(xs) * 1.3)
    ax.axhspan(ceiling[1], ceiling[2], color="#cccccc", alpha=0.5, lw=0)
    ax.axhline(ceiling[0], color="#4d4d4d", lw=1, label="ceiling (sim p_success)")
    ax.axhline(picker, color="#4d4d4d", lw=1, ls="--", label="engineered picker")
    for kind, colour in zip(KINDS, ("#1f77b4", "#d62728", "#2ca02c"), strict=True):
        mine = sorted((p for p in points if p.kind == kind), key=lambda p: p.n_train)
        if not mine:
            continue
        x = np.array([p.n_train for p in mine], dtype=np.float64)
        y = np.array([p.auc for p in mine])
        err = np.array([[p.auc - p.low for p in mine], [p.high - p.auc for p in mine]])
        ax.errorbar(x, y, yerr=err, color=colour, marker="o", capsize=3, label=kind)
    ax.set_xscale("log")
    ax.set_xlim(*span)
    # The measured sizes as the ticks: log-scale minor labels (2x10^2 ...) overlap at these spans.
    ticks = sorted(set(xs))
    ax.set_xticks(ticks, [f"{n:,}" for n in ticks])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("training picks (log scale)")
    ax.set_ylabel("test AUC (95 % scene-bootstrap interval)")
    ax.legend(fontsize=8, loc="lower right")
    figure.tight_layout()
    written = []
    for suffix in (".png", ".svg"):
        path = out.with_suffix(suffix)
        figure.savefig(path, dpi=120, metadata={"Date": None} if suffix == ".svg" else None)
        written.append(path)
    return written
