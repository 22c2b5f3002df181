"""Chapter 7 figures, named after the thesis's (PNG + PDF in figures/ch7/).

7.3, 7.4, 7.5 and 7.7: mean raw DTW with error bars against the damage level, both systems (the intact
systems as dashed reference lines when the baseline ran); 7.6: every trial's pen path overlaid per
single-column level, level 0 (intact) included, Modular above and Monolithic below.

Error bars: the standard error of the mean over a level's trials (``error_bars="sem"``, default), or the
author's std (ddof 0) / sqrt(number of levels) (``"author"``, the author's IJCNN2017-2 DWT-TESTER.ipynb
cell 13, the bars of the thesis's figures); each figure's title says which.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lsmarm.plotting import save_figure  # noqa: E402

from .config import FIGURE, FIGURE_7_6_LIMITS_M, THESIS_RESULTS, UNIT  # noqa: E402
from .experiment import curve, error_bar, level  # noqa: E402

COLOUR = {"modular": "tab:red", "monolithic": "tab:blue"}  # the author's colours (DWT-TESTER cell 13)
MARKER = {"modular": "o", "monolithic": "s"}
STYLE = {"modular": "--", "monolithic": "-"}
NAME = {"modular": "Modular", "monolithic": "Monolithic"}
XLABEL = {"connections": "decimated internal connections per column (%)",
          "neurons": "decimated neurons per column (neurons)",
          "column": "decimated neurons in one random column (neurons)",
          "columns": "decimated columns (columns)"}
TITLE = {"connections": "decimated internal connections", "neurons": "decimated neurons (every column)",
         "column": "decimated neurons, single column", "columns": "decimated columns"}
STEM = {"connections": "fig7_3_connections", "neurons": "fig7_4_neurons", "column": "fig7_5_single_column",
        "columns": "fig7_7_columns"}
BARS = {"sem": "bars: standard error of the mean over the {n} trials of a level",
        "author": "bars: the author's std (ddof 0) / sqrt({k} levels), not the standard error"}


def _save(fig, folder: Path, name: str) -> list[Path]:
    return save_figure(fig, folder, name, dpi=120)


def fig_curve(folder: Path, analysis: dict, experiment: str, rule: str = "sem") -> list[Path]:
    """7.3 / 7.4 / 7.5 / 7.7: mean raw DTW +- bars per level, the levels evenly spaced as in the thesis."""
    fig, ax = plt.subplots(figsize=(9, 5))
    lv = analysis["levels"][experiment]
    x = np.arange(len(lv))
    for s in analysis["systems"]:
        _, m, err, med = curve(analysis, experiment, s, rule)
        ax.errorbar(x, m, err, marker=MARKER[s], ms=7, lw=2, ls=STYLE[s], capsize=4, color=COLOUR[s],
                    label=f"{NAME[s]} (mean)")
        ax.plot(x, med, ls="none", marker="_", ms=12, mew=2, color=COLOUR[s], alpha=0.7, label=f"{NAME[s]} (median)")
        if experiment == "column":
            th = THESIS_RESULTS["figure_7_5"][s]
            pos = [i for i, a in enumerate(lv) if a in th]
            ax.plot(pos, [th[lv[i]] for i in pos], ls=":", marker=MARKER[s], mfc="white", ms=6, lw=1, color=COLOUR[s],
                    alpha=0.7, label=f"{NAME[s]}: the author's Figure 7.5 (read off, mean)")
        base = analysis["intact"].get(s)
        if base is not None:
            bm = base.dtw.mean()
            be = error_bar(base.dtw, rule, len(lv))
            ax.axhline(bm, color=COLOUR[s], ls=":", lw=1.2, label=f"{NAME[s]} intact: {bm:.1f} +- {be:.1f} m")
    ax.set_xticks(x, [f"{a:g}" for a in lv])
    ax.set(xlim=(-0.7, len(lv) - 0.3), xlabel=XLABEL[experiment], ylabel="raw DTW path cost (m)")
    bars = BARS[rule].format(n=analysis["n"], k=len(lv))
    ax.set_title(f"Figure {FIGURE[experiment]}: {TITLE[experiment]}\n{bars}", fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    rank = [0 if x.endswith("(mean)") else 1 if "(median)" in x else 2 if "author" in x else 3 for x in labels]
    order = sorted(range(len(labels)), key=lambda i: (rank[i], i))
    ax.legend([handles[i] for i in order], [labels[i] for i in order], fontsize=8, loc="upper left",
              bbox_to_anchor=(1.01, 1.0))  # beside the axes: off the data
    return _save(fig, folder, STEM[experiment])


def fig_shapes(folder: Path, analysis: dict) -> list[Path]:
    """7.6: every trial's pen path (relative to its start) per single-column level, 0 (intact) first."""
    levels = list(analysis["levels"]["column"])
    if analysis["intact"]:
        levels = [0.0] + levels
    systems = analysis["systems"]
    lo, hi = FIGURE_7_6_LIMITS_M
    fig, axes = plt.subplots(len(systems), len(levels), figsize=(1.6 * len(levels) + 1, 1.9 * len(systems) + 1),
                             squeeze=False)
    from matplotlib.collections import LineCollection

    for i, s in enumerate(systems):
        for j, a in enumerate(levels):
            ax = axes[i, j]
            lv = level(analysis, "column", s, a)
            if lv is not None and lv.xy is not None:
                colours = [f"C{k % 10}" for k in range(lv.n)]
                ax.add_collection(LineCollection(list(lv.xy), colors=colours, linewidths=0.4, rasterized=True))
            ax.set(xlim=(lo, hi), ylim=(lo, hi), aspect="equal", xticks=[], yticks=[])
            if i == len(systems) - 1:
                ax.set_xlabel(f"({a:g})")
            if j == 0:
                ax.set_ylabel(NAME[s])
    fig.supxlabel(f"{UNIT['column']} (x and y of every panel: {lo:g} to {hi:g} m from the pen's start)", fontsize=9)
    fig.suptitle(f"Figure 7.6: the shapes behind Figure 7.5, all {analysis['n']} trials of every level overlaid "
                 "(0 = intact)", fontsize=10)
    fig.tight_layout()
    return _save(fig, folder, "fig7_6_single_column_shapes")


def make_all(result, analysis: dict, folder: str | Path) -> tuple[list[Path], list[str]]:
    """Every chapter-7 figure this run's experiments allow, drawn by forked processes
    (:func:`lsmarm.plotting.draw_all`); returns (paths, warnings)."""
    from functools import partial

    from lsmarm.plotting import draw_all

    folder = Path(folder)
    rule = result.config.error_bars
    warnings: list[str] = []
    jobs = [partial(fig_curve, folder, analysis, e, rule) for e in analysis["experiments"]]
    if "column" in analysis["experiments"]:
        jobs.append(partial(fig_shapes, folder, analysis))
    else:
        warnings.append("Figure 7.6 skipped: the single-column experiment was not run")
    return draw_all(jobs), warnings
