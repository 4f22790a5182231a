"""Figures of a report, drawn with matplotlib's object API (no pyplot, no global backend state).

Each figure is saved as SVG (text kept as text) for the HTML page, and as PNG for slides when a
caller asks for it. Every text of a figure is plain text: model names come from checkpoints anyone can
write, and matplotlib would parse one holding two ``$`` as mathtext (``$\\undefinedcmd$`` raises
while the figure is drawn) or hand it to LaTeX; `save` switches both off on every text it draws.
Metadata carries no date and SVG ids are salted with a constant, so the same rows give the same
bytes.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure as MplFigure

from pickeval.metrics.ranking import average_precision_score, precision_recall_curve
from pickeval.reports.content import Figure

if TYPE_CHECKING:
    from collections.abc import Sequence

    from matplotlib.axes import Axes
    from numpy.typing import NDArray

    from pickeval.reports.scores import RunScores
    from pickeval.reports.stored import RunRows

__all__ = [
    "breakdown_figure",
    "calibration_figure",
    "confusion_figure",
    "failure_pr_figure",
    "histogram_figure",
    "leaderboard_figure",
    "roc_figure",
    "save",
]

_RC: dict[Any, Any] = {
    "svg.fonttype": "none",
    "svg.hashsalt": "pickeval",
    "font.size": 9.0,
    # texts made while a figure is drawn (tick labels) are born plain; `_plain_text` does the others
    "text.parse_math": False,
    "text.usetex": False,
}
COLOURS = ("#4d4d4d", "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf")
"""The baseline in grey, the models after it."""


def _plain_text(figure: MplFigure) -> None:
    """Every text of ``figure`` (titles, labels, legends, annotations, tick labels) drawn as the
    characters it holds: no mathtext between ``$`` signs, no LaTeX."""
    from matplotlib.text import Text

    for text in figure.findobj(Text):
        text.set_parse_math(False)
        text.set_usetex(False)


def save(figure: MplFigure, name: str, caption: str) -> Figure:
    import matplotlib as mpl

    _plain_text(figure)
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


def _panels(count: int, *, width: float = 3.3, height: float = 3.0) -> list[Axes]:
    columns = min(count, 3)
    lines = -(-count // columns)
    figure = _figure(width * columns + 0.3, height * lines)
    axes = list(figure.subplots(lines, columns, squeeze=False).ravel())
    for ax in axes[count:]:
        ax.set_visible(False)
    return axes[:count]


def roc_figure(rows: RunRows, models: Sequence[str]) -> Figure:
    """ROC curves with their bands: one panel per model, each beside the baseline (grey), so the
    bands stay readable however many models are compared."""
    base = rows.baseline_id
    compared = [m for m in models if m != base] or [base]
    axes = _panels(len(compared))
    for ax, mid in zip(axes, compared, strict=True):
        for k, drawn in enumerate(models):
            if drawn not in (base, mid):
                continue
            series = rows.series(drawn, "roc.tpr", "fpr")
            if not series:
                continue
            x = [float(r.slice_value) for r in series]
            colour = COLOURS[k % len(COLOURS)]
            _band(ax, x, [r.low for r in series], [r.high for r in series], colour)
            auc = rows.value(drawn, "auc", method="delong")
            label = rows.names.get(drawn, drawn) + (f" (AUC {auc:.3f})" if auc is not None else "")
            _line(ax, x, [r.value for r in series], color=colour, label=label, linewidth=1.4)
        ax.plot([0, 1], [0, 1], color="#999999", linewidth=0.8, linestyle=":")
        ax.set(
            xlim=(0, 1), ylim=(0, 1.01), xlabel="failures accepted (FPR)", ylabel="successes accepted (TPR)"
        )
        ax.set_title(f"{rows.names.get(mid, mid)} vs {rows.names.get(base, base)}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=7)
    figure = axes[0].get_figure()
    assert isinstance(figure, MplFigure)
    return save(
        figure, "roc", "ROC curves, each model beside the baseline (grey); shaded: 95% scene-bootstrap band."
    )


def _failure_precision(
    tpr: Sequence[float | None], recall: NDArray[np.float64], n_fail: int, n_succ: int
) -> list[float]:
    t = np.array([np.nan if v is None else v for v in tpr], np.float64)
    caught, wrong = n_fail * recall, n_succ * (1.0 - t)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(caught + wrong > 0, caught / (caught + wrong), np.nan).tolist()  # type: ignore[no-any-return]


def failure_pr_figure(rows: RunRows, models: Sequence[str], scores: RunScores | None = None) -> Figure | None:
    """Precision-recall with the failure as the positive class: of the picks a model rejects, the
    share that would have failed, against the share of all failures it rejects. From the stored
    scores when given (exact steps, average precision for failures in the legend), else derived from
    the stored ROC curve: rejecting below a threshold catches N(1 - FPR) failures and P(1 - TPR)
    successes (with the baseline's band)."""
    figure = _figure(4.6, 3.8)
    ax = figure.add_subplot()
    if scores is not None:
        failed = ~scores.labels
        for k, mid in enumerate(models):
            precision, recall, _ = precision_recall_curve(failed, -scores.scores[mid])
            ap = average_precision_score(failed, -scores.scores[mid])
            label = f"{rows.names.get(mid, mid)} (AP {ap:.3f})"
            colour = COLOURS[k % len(COLOURS)]
            ax.step(recall, precision, where="post", color=colour, linewidth=1.4, label=label)
        return _finish_pr(rows, figure, ax, "from the stored scores of the run's picks")
    drawn = False
    for k, mid in enumerate(models):
        series = rows.series(mid, "roc.tpr", "fpr")
        first = rows.get(mid, "auc", method="delong")
        if not series or first is None or not first.n_failure:
            continue
        n_fail, n_succ = first.n_failure, first.n_success
        fpr = np.array([float(r.slice_value) for r in series])
        recall = 1.0 - fpr
        colour = COLOURS[k % len(COLOURS)]

        # a higher TPR rejects fewer successes: the TPR band's high end is the precision's; one band
        # (the baseline's), as several overlapping bands hide each other
        if mid == rows.baseline_id:
            _band(
                ax,
                recall.tolist(),
                _failure_precision([r.high for r in series], recall, n_fail, n_succ),
                _failure_precision([r.low for r in series], recall, n_fail, n_succ),
                colour,
            )
        ax.plot(
            recall,
            _failure_precision([r.value for r in series], recall, n_fail, n_succ),
            color=colour,
            linewidth=1.4,
            label=rows.names.get(mid, mid),
        )
        drawn = True
    if not drawn:
        return None
    return _finish_pr(rows, figure, ax, "derived from the stored ROC curves; shaded: the baseline's 95% band")


def _finish_pr(rows: RunRows, figure: MplFigure, ax: Axes, source: str) -> Figure:
    base = rows.get(rows.baseline_id, "auc", method="delong")
    if base is not None and base.n:
        ax.axhline(base.n_failure / base.n, color="#999999", linewidth=0.8, linestyle=":", label="chance")
    ax.set(
        xlim=(0, 1),
        ylim=(0, 1.01),
        xlabel="recall: share of failures rejected",
        ylabel="precision: rejected picks that fail",
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7)
    return save(
        figure,
        "pr",
        f"Precision-recall with the failure as the positive class ({source}; dotted: the failure share, "
        "what rejecting at random achieves).",
    )


def calibration_figure(
    rows: RunRows, models: Sequence[str], scores: RunScores | None = None
) -> Figure | None:
    """Observed success rate against mean predicted probability in quantile bins (equal numbers of
    picks a bin, so the rare low probabilities get bins of their own), with each bin's count."""
    probability = [m for m in models if rows.value(m, "brier") is not None]
    if scores is None or not probability:
        return None
    # one panel per model, each zoomed to its own probabilities: near-certain models crowd into a
    # sliver of a shared [0, 1] square
    axes = _panels(len(probability), width=3.3, height=3.1)
    n_bins = max(3, min(10, scores.labels.size // 20))  # about 20 picks a bin at least
    for ax, mid in zip(axes, probability, strict=True):
        k = list(models).index(mid)
        p = scores.scores[mid]
        edges = np.unique(np.quantile(p, np.linspace(0.0, 1.0, n_bins + 1)))
        index = np.clip(np.searchsorted(edges, p, side="right") - 1, 0, max(edges.size - 2, 0))
        xs, ys, lo, hi, counts = [], [], [], [], []
        for b in range(max(edges.size - 1, 1)):
            members = index == b
            n = int(members.sum())
            if not n:
                continue
            rate = float(scores.labels[members].mean())
            low, high = _wilson(rate, n)
            xs.append(float(p[members].mean()))
            ys.append(rate)
            lo.append(low)
            hi.append(high)
            counts.append((n, n - int(scores.labels[members].sum())))
        colour = COLOURS[k % len(COLOURS)]
        ax.errorbar(
            xs,
            ys,
            yerr=np.vstack([np.maximum(np.array(ys) - lo, 0), np.maximum(np.array(hi) - ys, 0)]),
            marker="o",
            markersize=3,
            capsize=2,
            linewidth=1.2,
            color=colour,
        )
        for j, (x, y, (n, failures)) in enumerate(zip(xs, ys, counts, strict=True)):
            ax.annotate(
                f"{n} ({failures} f)",
                (x, y),
                textcoords="offset points",
                xytext=(4, -10 if j % 2 else 5),
                fontsize=6,
                color=colour,
            )
        spread = max(max(xs) - min(xs), 0.02)
        x0, x1 = max(0.0, min(xs) - 0.15 * spread), min(1.01, max(xs) + 0.15 * spread)
        y0 = max(0.0, min(*lo, x0) - 0.02)
        ax.plot([0, 1], [0, 1], color="#999999", linewidth=0.8, linestyle=":")
        ax.set(xlim=(x0, x1), ylim=(y0, 1.005), xlabel="mean predicted success probability")
        ax.set_ylabel("observed success rate", fontsize=8)
        ax.set_title(f"{rows.names.get(mid, mid)} ({len(xs)} bins)", fontsize=9)
        ax.grid(alpha=0.3)
    figure = axes[0].get_figure()
    assert isinstance(figure, MplFigure)
    return save(
        figure,
        "calibration",
        "Reliability in quantile bins (equal picks a bin), each model on its own scale; labels: picks "
        "(failures) a bin; bars: 95% Wilson interval; dotted: calibrated.",
    )


def _wilson(rate: float, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(centre - half), float(centre + half)


def histogram_figure(rows: RunRows, models: Sequence[str], scores: RunScores | None) -> Figure | None:
    """Each model's scores of successful and of failed picks (densities on shared bins)."""
    if scores is None:
        return None
    axes = _panels(len(models), width=3.0, height=2.5)
    failed = ~scores.labels
    for k, (ax, mid) in enumerate(zip(axes, models, strict=True)):
        s = scores.scores[mid]
        low, high = np.quantile(s, [0.005, 0.995])
        bins: list[float] = np.linspace(low, high if high > low else low + 1.0, 31).tolist()
        clipped = np.clip(s, bins[0], bins[-1])
        ax.hist(
            clipped[~failed],
            bins=bins,
            density=True,
            color=COLOURS[k % len(COLOURS)],
            alpha=0.45,
            label=f"success ({int((~failed).sum())})",
        )
        ax.hist(
            clipped[failed],
            bins=bins,
            density=True,
            histtype="step",
            color="#d62728",
            linewidth=1.4,
            label=f"failure ({int(failed.sum())})",
        )
        ax.set_title(rows.names.get(mid, mid), fontsize=9)
        ax.set_xlabel("score", fontsize=8)
        ax.set_yticks([])
        ax.legend(fontsize=7, loc="upper left")
    figure = axes[0].get_figure()
    assert isinstance(figure, MplFigure)
    return save(
        figure,
        "histograms",
        "Scores of successful and failed picks per model (densities; 0.5% tails clipped).",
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
    rows: RunRows,
    models: Sequence[str],
    codes: Sequence[str],
    acceptance: float,
    *,
    enough: set[tuple[str, str, str]] | None = None,
) -> Figure | None:
    """Relative change of each failure code against the baseline over the acceptance grid, drawn
    only at the (model, code, acceptance) points of ``enough`` (all when None): a change resting on a
    handful of failures is noise, and the tables say "too few" there. None when nothing is drawable."""
    compared = [m for m in models if m != rows.baseline_id]

    def drawable(mid: str, code: str, value: str) -> bool:
        return enough is None or (mid, code, value) in enough

    shown = [
        c for c in codes if any(drawable(m, c, v) for m in compared for v in rows.slice_values("acceptance"))
    ]
    if not compared or not shown:
        return None
    columns = min(3, len(shown))
    lines = -(-len(shown) // columns)
    figure = _figure(2.4 * columns + 0.3, 2.3 * lines)
    axes = figure.subplots(lines, columns, squeeze=False).ravel()
    for ax, code in zip(axes, shown, strict=False):
        for mid in compared:
            k = list(models).index(mid)
            series = [
                r
                for r in rows.series(mid, f"failure_rate_change.{code}", "acceptance")
                if drawable(mid, code, r.slice_value)
            ]
            if not series:
                continue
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
    for ax in axes[len(shown) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7, loc="upper right")
    figure.supxlabel("acceptance rate", fontsize=9)
    figure.supylabel("relative change vs baseline", fontsize=9)
    left_out = [c for c in codes if c not in shown]
    caption = (
        "Failure rate among accepted picks relative to the baseline at the same acceptance, per failure code "
        "(-100% = none left; shaded: 95% scene-bootstrap band; dotted: the operating acceptance); drawn "
        "where model and baseline together accept enough failures of the code"
        + (f" (never for {', '.join(left_out)})." if left_out else ".")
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
