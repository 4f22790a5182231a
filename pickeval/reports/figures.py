"""Figures of a report, drawn with matplotlib's object API (no pyplot, no global backend state).

Each figure is saved as SVG (text kept as text) for the HTML page, and as PNG for slides when a
caller asks for it. Metadata carries no date and SVG ids are salted with a constant, so the same rows give the
same bytes.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure as MplFigure

from pickeval.reports.content import Figure

if TYPE_CHECKING:
    from collections.abc import Sequence

    from matplotlib.axes import Axes

    from pickeval.reports.stored import RunRows

__all__ = [
    "breakdown_figure",
    "calibration_figure",
    "confusion_figure",
    "curve_figure",
    "leaderboard_figure",
    "save",
]

_RC: dict[Any, Any] = {"svg.fonttype": "none", "svg.hashsalt": "pickeval", "font.size": 9.0}
COLOURS = ("#4d4d4d", "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf")
"""The baseline in grey, the models after it."""


def save(figure: MplFigure, name: str, caption: str) -> Figure:
    import matplotlib as mpl

    with mpl.rc_context(_RC):
        svg = io.BytesIO()
        figure.savefig(svg, format="svg", metadata={"Date": None})

    def draw_png() -> bytes:
        with mpl.rc_context(_RC):
            png = io.BytesIO()
            figure.savefig(png, format="png", dpi=150, metadata={"Software": None})
        return png.getvalue()

    return Figure(name, caption, svg.getvalue(), draw_png)


def _figure(width: float, height: float) -> MplFigure:
    import matplotlib as mpl

    with mpl.rc_context(_RC):
        return MplFigure(figsize=(width, height), layout="constrained")


def _nan(value: float | None) -> float:
    return np.nan if value is None else value


def _line(ax: Axes, x: Sequence[float], y: Sequence[float | None], **style: object) -> None:
    ax.plot(x, [np.nan if v is None else v for v in y], **style)  # type: ignore[arg-type]


def _band(
    ax: Axes, x: Sequence[float], low: Sequence[float | None], high: Sequence[float | None], colour: str
) -> None:
    lo = np.array([np.nan if v is None else v for v in low], np.float64)
    hi = np.array([np.nan if v is None else v for v in high], np.float64)
    ax.fill_between(x, lo, hi, color=colour, alpha=0.15, linewidth=0, step=None)


def curve_figure(rows: RunRows, models: Sequence[str], *, kind: str) -> Figure:
    """ROC (``kind`` "roc") or precision-recall ("pr") curves of ``models`` with their bands."""
    metric, column = ("roc.tpr", "fpr") if kind == "roc" else ("pr.precision", "recall")
    figure = _figure(4.6, 3.8)
    ax = figure.add_subplot()
    for k, mid in enumerate(models):
        series = rows.series(mid, metric, column)
        if not series:
            continue
        x = [float(r.slice_value) for r in series]
        colour = COLOURS[k % len(COLOURS)]
        _band(ax, x, [r.low for r in series], [r.high for r in series], colour)
        auc = (
            rows.value(mid, "auc", method="delong") if kind == "roc" else rows.value(mid, "average_precision")
        )
        label = f"{rows.names.get(mid, mid)} ({'AUC' if kind == 'roc' else 'AP'} {auc:.3f})" if auc else mid
        _line(ax, x, [r.value for r in series], color=colour, label=label, linewidth=1.6)
    if kind == "roc":
        ax.plot([0, 1], [0, 1], color="#999999", linewidth=0.8, linestyle=":")
        ax.set(
            xlabel="false-positive rate (failures accepted)", ylabel="true-positive rate (successes accepted)"
        )
    else:
        base = next((rows.get(m, "auc", method="delong") for m in models), None)
        if base is not None and base.n:
            ax.axhline(base.n_success / base.n, color="#999999", linewidth=0.8, linestyle=":")
        ax.set(xlabel="recall (successes accepted)", ylabel="precision (accepted that succeed)")
    ax.set(xlim=(0, 1), ylim=(0, 1.01))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right" if kind == "roc" else "lower left", fontsize=8)
    title = "ROC curves" if kind == "roc" else "Precision-recall curves"
    caption = f"{title} on the evaluated picks; shaded: 95% scene-bootstrap band."
    return save(figure, kind, caption)


def calibration_figure(rows: RunRows, models: Sequence[str]) -> Figure | None:
    """Observed success rate against mean predicted probability, per bin, for probability models."""
    drawn = [m for m in models if rows.series(m, "calibration.observed", "probability_bin")]
    if not drawn:
        return None
    figure = _figure(4.6, 3.8)
    ax = figure.add_subplot()
    ax.plot([0, 1], [0, 1], color="#999999", linewidth=0.8, linestyle=":", label="calibrated")
    for mid in drawn:
        k = list(models).index(mid)
        observed = rows.series(mid, "calibration.observed", "probability_bin")
        predicted = {
            r.slice_value: r.value for r in rows.series(mid, "calibration.predicted", "probability_bin")
        }
        x = np.array([_nan(predicted.get(r.slice_value)) for r in observed], np.float64)
        y = np.array([np.nan if r.value is None else r.value for r in observed], np.float64)
        lo = np.array([np.nan if r.low is None else r.low for r in observed], np.float64)
        hi = np.array([np.nan if r.high is None else r.high for r in observed], np.float64)
        ece = rows.value(mid, "ece")
        label = f"{rows.names.get(mid, mid)} (ECE {ece:.3f})" if ece is not None else rows.names.get(mid, mid)
        ax.errorbar(
            x,
            y,
            yerr=np.vstack([np.maximum(y - lo, 0), np.maximum(hi - y, 0)]),
            marker="o",
            markersize=3,
            capsize=2,
            linewidth=1.2,
            color=COLOURS[k % len(COLOURS)],
            label=label,
        )
    ax.set(xlim=(0, 1), ylim=(0, 1.01), xlabel="mean predicted probability", ylabel="observed success rate")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    return save(
        figure, "calibration", "Reliability: observed success rate per probability bin (bars: 95% band)."
    )


def confusion_figure(rows: RunRows, models: Sequence[str], *, point: str) -> Figure:
    """The confusion matrices of ``models`` at operating point ``point``, side by side."""
    figure = _figure(2.3 * len(models) + 0.4, 2.6)
    axes = figure.subplots(1, len(models), squeeze=False)[0]
    for ax, mid in zip(axes, models, strict=True):
        cells = [
            [rows.value(mid, f"{point}.{q}") or 0.0 for q in pair] for pair in (("tp", "fn"), ("fp", "tn"))
        ]
        matrix = np.array(cells, np.float64)
        ax.imshow(matrix / max(matrix.sum(), 1.0), cmap="Blues", vmin=0, vmax=1)
        for (i, j), value in np.ndenumerate(matrix):
            ax.text(j, i, f"{value:.0f}", ha="center", va="center", fontsize=10)
        ax.set_xticks([0, 1], ["accepted", "rejected"])
        ax.set_yticks([0, 1], ["success", "failure"])
        ax.set_title(rows.names.get(mid, mid), fontsize=9)
    return save(
        figure, "confusion", "Confusion matrices at the operating point (rows: outcome; columns: decision)."
    )


def breakdown_figure(
    rows: RunRows, models: Sequence[str], codes: Sequence[str], acceptance: float
) -> Figure | None:
    """Relative change of each failure code against the baseline over the acceptance grid."""
    compared = [m for m in models if m != rows.baseline_id]
    if not compared or not codes:
        return None
    columns = 3
    lines = -(-len(codes) // columns)
    figure = _figure(7.2, 2.3 * lines)
    axes = figure.subplots(lines, columns, squeeze=False).ravel()
    for ax, code in zip(axes, codes, strict=False):
        for mid in compared:
            k = list(models).index(mid)
            series = rows.series(mid, f"failure_rate_change.{code}", "acceptance")
            x = [float(r.slice_value) for r in series]
            colour = COLOURS[k % len(COLOURS)]
            _band(ax, x, [r.low for r in series], [r.high for r in series], colour)
            _line(
                ax, x, [r.value for r in series], color=colour, linewidth=1.3, label=rows.names.get(mid, mid)
            )
        ax.axhline(0.0, color="#4d4d4d", linewidth=0.8)
        ax.axvline(acceptance, color="#999999", linewidth=0.8, linestyle=":")
        ax.set_title(code, fontsize=9)
        ax.set_xlim(0.0, 1.0)  # the same grid in every panel, also where a code has no rate
        ax.set_ylim(-1.05, 2.0)
        ax.grid(alpha=0.3)
    for ax in axes[len(codes) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7, loc="upper right")
    figure.supxlabel("acceptance rate", fontsize=9)
    figure.supylabel("relative change vs baseline", fontsize=9)
    caption = (
        "Failure rate among accepted picks relative to the baseline at the same acceptance, per failure code "
        "(-100% = none left; shaded: 95% scene-bootstrap band; dotted: the operating acceptance)."
    )
    return save(figure, "breakdown", caption)


def leaderboard_figure(
    points: Sequence[tuple[str, float, float, float, float | None, bool]],
) -> Figure | None:
    """AUC of each evaluated checkpoint in the order given (label, AUC, low, high, baseline AUC, best)."""
    if not points:
        return None
    figure = _figure(max(4.0, 0.5 * len(points) + 2.0), 3.2)
    ax = figure.add_subplot()
    x = np.arange(len(points))
    auc = np.array([p[1] for p in points])
    err = np.vstack([auc - np.array([p[2] for p in points]), np.array([p[3] for p in points]) - auc])
    ax.errorbar(x, auc, yerr=np.maximum(err, 0), fmt="o", color=COLOURS[1], capsize=3, label="checkpoint AUC")
    base = [np.nan if p[4] is None else p[4] for p in points]
    ax.plot(x, base, "s", color=COLOURS[0], markersize=4, label="baseline AUC")
    for k, p in enumerate(points):
        if p[5]:
            ax.plot([k], [p[1]], "*", color=COLOURS[2], markersize=12, label="best")
    ax.set_xticks(x, [p[0] for p in points], rotation=30, ha="right", fontsize=7)
    ax.set_ylabel("AUC (95% scene bootstrap)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save(
        figure,
        "leaderboard",
        "AUC of every evaluated checkpoint (oldest left) beside the baseline on its picks.",
    )
