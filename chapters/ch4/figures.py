"""Chapter 4 figures, named after the thesis's (PNG + PDF in figures/ch4/).

4.2 the lines on the table; 4.4 the 4 x 4 joint curves against the teacher; 4.5 the lines drawn (the
MuJoCo arm replaying the commanded joints); 4.6 the error over time (mean +- standard error); the
chapter-3 comparison (error over the movement, ours for chapter 3's Set B beside chapter 4's); the input
patterns of the four starts on the raw-joint grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lsmarm.plotting import save_figure  # noqa: E402

from .experiment import DT_MS, JOINTS  # noqa: E402

DPI = 110
LINE_COLOURS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green", 4: "tab:red"}


def _save(fig, folder, name: str) -> list[Path]:
    """Five ticks at most per axis (tick-label layout is most of a figure's drawing time), then PNG + PDF."""
    from matplotlib.ticker import MaxNLocator

    for ax in fig.axes:
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.yaxis.set_major_locator(MaxNLocator(5))
    return save_figure(fig, folder, name, dpi=DPI)


def _t_ms(T: int) -> np.ndarray:
    return np.arange(T) * DT_MS


def _trial_colours(n: int):
    return plt.cm.viridis(np.linspace(0.0, 0.9, max(n, 1)))


def _grid(k: int):
    rows = 1 if k == 1 else 2
    cols = 1 if k == 1 else (k + 1) // 2
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.4 * rows), squeeze=False)
    return fig, axes.ravel()


def fig_lines(exp, folder: Path) -> list[Path]:
    """4.2: the four lines at their places on the table (world frame), the origin and the arm's mount."""
    from lsmarm.robots import baxter

    fig, ax = plt.subplots(figsize=(6.4, 5))
    for n, s in exp.lines.items():
        ax.plot(s.xy[:, 0], s.xy[:, 1], "-", lw=2.5, color=LINE_COLOURS[n], label=f"line {n}")
        ax.plot(*s.xy[0], "o", color=LINE_COLOURS[n], ms=7)
        ax.annotate(f"{n}", s.xy[0], textcoords="offset points", xytext=(6, 6), color=LINE_COLOURS[n])
    o = (exp.config.origin_x, exp.config.origin_y)
    ax.plot(*o, "k+", ms=12, mew=2, label=f"origin ({o[0]:.2f}, {o[1]:.2f}) m")
    sq = baxter.pen_tip(baxter.SQUARE_START)  # for orientation: where chapter 5's shapes start
    ax.plot(sq[0], sq[1], "kx", ms=8, label="chapter 5's start pose (pen tip)")
    ax.set(xlabel="table x, world frame (m)", ylabel="table y, world frame (m)", aspect="equal",
           title="Figure 4.2: the chapter-3 lines / 3 on the table (dots: starts)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return _save(fig, folder, "fig4_2_lines")


def fig_joint_curves(exp, analysis: dict, folder: Path) -> list[Path]:
    """4.4: joint curves of the thesis-sized sample (coloured) against the teacher (thick blue), one row per
    line, one column per joint."""
    n = analysis["n"]
    lines = analysis["lines"]
    fig, axes = plt.subplots(len(lines), 4, figsize=(14, 2.6 * len(lines)), squeeze=False, sharex=True)
    for r, (ln, a) in enumerate(lines.items()):
        s = exp.lines[ln]
        t = _t_ms(s.teacher.shape[0])
        cols = _trial_colours(n)
        for j in range(4):
            ax = axes[r, j]
            for i in range(min(n, a["N"])):
                ax.plot(t, a["command"][i, :, j], lw=0.8, color=cols[i])
            ax.plot(t, s.teacher[:, j], lw=2.2, color="tab:blue", alpha=0.6)
            ax.set(xlabel="time (ms)" if r == len(lines) - 1 else "", ylabel=f"line {ln}\n{JOINTS[j]} (rad)"
                   if j == 0 else f"{JOINTS[j]} (rad)")
            if r == 0:
                ax.set_title(JOINTS[j])
    fig.suptitle(f"Figure 4.4: joint curves of {n} test trials per line (colours) against the teacher (thick blue)")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.06, top=0.93, wspace=0.4, hspace=0.3)
    return _save(fig, folder, "fig4_4_joint_curves")


def fig_drawn_lines(exp, analysis: dict, folder: Path) -> list[Path]:
    """4.5: the lines the MuJoCo arm draws replaying each trial's commanded joints (coloured) over the
    planned line (thick black)."""
    n = analysis["n"]
    lines = analysis["lines"]
    fig, axes = _grid(len(lines))
    half = 0.6 * max(exp.lines[k].length for k in lines)  # every panel the same scale
    for ax, (ln, a) in zip(axes, lines.items()):
        s = exp.lines[ln]
        cols = _trial_colours(n)
        ax.plot(s.xy[:, 0], s.xy[:, 1], "k-", lw=2.5, alpha=0.7)
        for i in range(min(n, a["N"])):
            ax.plot(a["tip"][i, :, 0], a["tip"][i, :, 1], lw=1.0, color=cols[i])
        ax.plot(*s.xy[0], "ko", ms=5)
        c = 0.5 * (s.xy[0] + s.xy[-1])
        ax.set(xlabel="table x (m)", ylabel="table y (m)", aspect="equal", title=f"line {ln}",
               xlim=(c[0] - half, c[0] + half), ylim=(c[1] - half, c[1] + half))
    for ax in axes[len(lines):]:
        ax.axis("off")
    fig.suptitle(f"Figure 4.5: planned lines (thick black, dot: start) and {n} test trials drawn by the MuJoCo arm")
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.08, top=0.9, wspace=0.3, hspace=0.3)
    return _save(fig, folder, "fig4_5_drawn_lines")


def fig_deviation(analysis: dict, folder: Path) -> list[Path]:
    """4.5, enlarged: each drawn trial's distance from its line over time (the deviations Figure 4.5's
    scale hides), and the commanded pen's (grey)."""
    n = analysis["n"]
    lines = analysis["lines"]
    fig, axes = _grid(len(lines))
    for ax, (ln, a) in zip(axes, lines.items()):
        cols = _trial_colours(n)
        t = _t_ms(a["T"])
        for i in range(min(n, a["N"])):
            ax.plot(t, 1000 * a["fk_path_dist"][i], lw=0.5, color="0.6")
            ax.plot(t, 1000 * a["path_dist"][i], lw=1.0, color=cols[i])
        ax.set(xlabel="time (ms)", ylabel="distance from the line (mm)", title=f"line {ln}")
        ax.set_ylim(bottom=0)
    for ax in axes[len(lines):]:
        ax.axis("off")
    fig.suptitle(f"Figure 4.5, enlarged: distance of the pen from its line, {n} trials per line "
                 "(colours: drawn by the MuJoCo arm; grey: commanded)")
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.08, top=0.91, wspace=0.22, hspace=0.32)
    return _save(fig, folder, "fig4_5b_deviation")


def _mean_se(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = x.mean(axis=0)
    se = x.std(axis=0, ddof=1) / np.sqrt(x.shape[0]) if x.shape[0] > 1 else np.zeros_like(m)
    return m, se


def fig_error(analysis: dict, folder: Path) -> list[Path]:
    """4.6: the error (distance between the pen and the teacher's pen at the same time) over time: mean of
    the thesis-sized sample (blue) +- standard error (red)."""
    n = analysis["n"]
    lines = analysis["lines"]
    fig, axes = _grid(len(lines))
    for ax, (ln, a) in zip(axes, lines.items()):
        e = 1000 * a["tip_err"][:n]
        m, se = _mean_se(e)
        t = _t_ms(e.shape[1])
        ax.plot(t, m, color="tab:blue", lw=2, label="mean")
        ax.plot(t, m + se, color="tab:red", lw=0.9, label="+- standard error")
        ax.plot(t, m - se, color="tab:red", lw=0.9)
        ax.set(xlabel="time (ms)", ylabel="error (mm)", title=f"line {ln}")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8, loc="upper left")
    for ax in axes[len(lines):]:
        ax.axis("off")
    fig.suptitle(f"Figure 4.6: error between the planned and the drawn pen position, {n} trials per line")
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.08, top=0.91, wspace=0.22, hspace=0.32)
    return _save(fig, folder, "fig4_6_error")


def fig_chapter3(analysis: dict, folder: Path) -> list[Path]:
    """Section 4.3's comparison: the error over the movement, as a percentage of the line's length, of our
    chapter-3 Set B (torque-driven arm) and of chapter 4 (mean +- standard error of n trials per line)."""
    n = analysis["n"]
    lines, ch3 = analysis["lines"], analysis["ch3"]
    fig, axes = _grid(len(lines))
    for ax, (ln, a) in zip(axes, lines.items()):
        for label, err, L, col in (("chapter 3, Set B (ours): torque-driven arm", ch3[ln]["err"][:n],
                                    ch3[ln]["length"], "tab:red"),
                                   ("chapter 4: joint positions", a["tip_err"][:n], a["length"], "tab:blue")):
            e = 100 * err / L
            m, se = _mean_se(e)
            t = np.linspace(0, 100, e.shape[1])
            ax.plot(t, m, color=col, lw=2, label=label)
            ax.fill_between(t, m - se, m + se, color=col, alpha=0.25, lw=0)
        ax.set(xlabel="time (% of the movement)", ylabel="error (% of the line's length)", title=f"line {ln}")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=7, loc="upper left")
    for ax in axes[len(lines):]:
        ax.axis("off")
    fig.suptitle(f"Section 4.3: the error accumulates in chapter 3, not in chapter 4 (mean +- SE, {n} trials per line)")
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.08, top=0.91, wspace=0.22, hspace=0.32)
    return _save(fig, folder, "fig4_ch3_comparison")


def fig_start_patterns(exp, folder: Path) -> list[Path]:
    """The raw-joint input grid: every line's joint curves as the input neurons that encode them (0 ..
    per_joint - 1 per joint); the four starts are different input patterns."""
    code = exp.code
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.4))
    for j, ax in enumerate(axes):
        for n, s in exp.lines.items():
            idx = code.indices(s.teacher)[:, j] % code.group_size
            ax.plot(_t_ms(len(idx)), idx, color=LINE_COLOURS[n], label=f"line {n}")
        ax.set(xlabel="time (ms)", ylabel="input neuron", title=f"{JOINTS[j]}: grid {code.grids[j][0]:.3f} .. "
               f"{code.grids[j][-1]:.3f} rad")
        ax.set_ylim(-1, code.group_size)
    axes[0].legend(fontsize=8)
    fig.suptitle("Input code: the teacher's raw joints on the 4 x 75 grid spanning the four lines")
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.15, top=0.8, wspace=0.3)
    return _save(fig, folder, "fig4_input_patterns")


@dataclass
class FigureView:
    """What the figures read of an experiment: its configuration, lines and input code."""

    config: object
    lines: dict
    code: object


def make_all(result, analysis: dict, folder: str | Path, processes: int = 2) -> list[Path]:
    """Every figure of the chapter, drawn by ``processes`` forked processes where the platform forks
    (:func:`lsmarm.plotting.draw_all`); returns the files written."""
    from functools import partial

    from lsmarm.plotting import draw_all

    exp, folder = result.experiment, Path(folder)
    view = FigureView(exp.config, exp.lines, exp.code)
    jobs = [partial(fig_joint_curves, view, analysis, folder), partial(fig_drawn_lines, view, analysis, folder),
            partial(fig_deviation, analysis, folder), partial(fig_error, analysis, folder),
            partial(fig_start_patterns, view, folder), partial(fig_lines, view, folder)]
    if analysis["ch3"]:
        jobs.insert(2, partial(fig_chapter3, analysis, folder))
    return draw_all(jobs, processes)
