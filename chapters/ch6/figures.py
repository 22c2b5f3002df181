"""Chapter 6 figures, named after the thesis's (PNG + PDF in figures/ch6/).

6.3 the signal-to-noise ratio of section 6.2.2; 6.4 the square's joint curves, teacher against the
produced commands; 6.5a-c per-trial DTW and ten drawn shapes at A_noise 1.0, 1.5 and 2.0; 6.6 and 6.7
the 3-D pen paths of Modular and Monolithic at the highest level; 6.8 mean +- standard error against
A_noise with the +10 %-per-step lines.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lsmarm.plotting import save_figure  # noqa: E402

from .config import FIGURE_6_5_LEVELS, THESIS_RESULTS  # noqa: E402
from .experiment import curve, figure_trials  # noqa: E402

DT_S = 0.002
COLOUR = {"modular": "tab:blue", "monolithic": "tab:red"}
MARKER = {"modular": "o", "monolithic": "v"}
NAME = {"modular": "Modular", "monolithic": "Monolithic"}
JOINTS = ("S0", "S1", "E1", "W1")
LIM = 0.105  # the author's 3-D figures: +-0.105 m on every axis (ICONIP2016_figures_generator.ipynb cell 9)


def _save(fig, folder: Path, name: str) -> list[Path]:
    return save_figure(fig, folder, name, dpi=120)


def _level(analysis: dict, system: str, level: float):
    for (s, a), lv in analysis["by"].items():
        if s == system and abs(a - level) < 1e-6:
            return lv
    return None


def fig_snr(folder: Path, delta_v_mv: float) -> list[Path]:
    """6.3 (section 6.2.2): SNR = (Delta V / A_noise)^2 against A_noise, and beside it a sinusoid of amplitude
    Delta V with Gaussian noise of sigma A_noise x 1 mV (the thesis's visual hint: signal power over noise
    power in the same ratio)."""
    a = np.linspace(1.0, 2.0, 101)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].plot(a, (delta_v_mv / a) ** 2, "k-")
    for x in (1.0, 1.5, 2.0):
        axes[0].plot(x, (delta_v_mv / x) ** 2, "ko")
        axes[0].annotate(f"{(delta_v_mv / x) ** 2:.2f}", (x, (delta_v_mv / x) ** 2), textcoords="offset points",
                         xytext=(6, 6))
    axes[0].set(xlabel="A_noise (noise sigma / 1 nA)", ylabel="SNR, (Delta V / A_noise)^2 (1)",
                title=f"SNR with Delta V = {delta_v_mv:.2f} mV")
    t = np.linspace(0.0, 1.0, 500)
    rng = np.random.default_rng(6)
    signal = delta_v_mv * np.sin(2 * np.pi * 2 * t)
    for k, x in enumerate((1.0, 1.5, 2.0)):
        axes[1].plot(t, signal + rng.normal(0.0, x, t.size) - 8 * k, lw=0.6)
        axes[1].plot(t, signal - 8 * k, "k-", lw=1.0)
        axes[1].text(1.02, -8 * k, f"A_noise {x:g}", va="center", fontsize=8)  # beside the row, off the data
    axes[1].set(xlabel="time (s)", ylabel="signal + noise, rows offset by 8 mV (mV)",
                title=f"amplitude {delta_v_mv:.1f} mV, noise sigma A_noise x 1 mV", xlim=(0.0, 1.2))
    axes[0].set_xlim(0.95, 2.15)
    fig.subplots_adjust(wspace=0.3)
    fig.suptitle("Figure 6.3 (section 6.2.2): signal-to-noise ratio against the noise level")
    return _save(fig, folder, "fig6_3_snr")


def fig_joints(folder: Path, setup, analysis: dict) -> list[Path]:
    """6.4: the square's joint curves: the teacher and the commands of the stored trials at the lowest level."""
    level = analysis["levels"][0]
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    t_teacher = np.arange(setup.teacher.shape[0]) * DT_S
    for j, name in enumerate(JOINTS):
        ax = axes[j]
        for s in analysis["systems"]:
            lv = _level(analysis, s, level)
            for k, (trial, cmd) in enumerate(sorted(lv.commands.items())):
                ax.plot(np.arange(cmd.shape[0]) * DT_S, cmd[:, j], color=COLOUR[s], lw=0.6, alpha=0.6, rasterized=True,
                        label=f"{NAME[s]} (trials 0-{len(lv.commands) - 1})" if k == 0 else None)
        ax.plot(t_teacher, setup.teacher[:, j], "k--", lw=1.6, label="teacher")
        ax.set(ylabel=f"{name} (rad)")
    axes[0].set_title(f"Figure 6.4: the square's joint curves, teacher and produced (A_noise {level:g})")
    axes[-1].set(xlabel="time (s)")
    axes[-1].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.35), ncol=3)  # below: off the data
    return _save(fig, folder, "fig6_4_square_joints")


def fig_dtw_level(folder: Path, analysis: dict, level: float, letter: str, reference: np.ndarray) -> list[Path]:
    """6.5a-c: ten drawn shapes of each system (top, the author's selection) and every trial's raw DTW with
    the means as dashed lines (bottom)."""
    mod, mono = _level(analysis, "modular", level), _level(analysis, "monolithic", level)
    trials = figure_trials(mod, mono)
    k = max(len(trials), 1)
    fig = plt.figure(figsize=(16, 6.5))
    gs = fig.add_gridspec(4, k, height_ratios=[1, 1, 0.25, 2.2])
    for row, lv in enumerate((mod, mono)):
        for col, trial in enumerate(trials):
            ax = fig.add_subplot(gs[row, col])
            xy = lv.tips[trial, :, :2]
            ax.plot(reference[:, 0], reference[:, 1], color="0.8", lw=0.8, rasterized=True)
            ax.plot(xy[:, 0], xy[:, 1], color=COLOUR[lv.system], lw=0.8, rasterized=True)
            ax.set(xlim=(-0.15, 0.15), ylim=(-0.15, 0.15), aspect="equal", xticks=[], yticks=[])
            if col == 0:
                ax.set_ylabel(NAME[lv.system][:3] + ".")
            if row == 1:
                ax.set_xlabel(f"trial {trial}")
    ax = fig.add_subplot(gs[3, :])
    for lv in (mod, mono):
        x = lv.sample
        ax.plot(np.arange(x.size), x, "-", marker=MARKER[lv.system], ms=4, lw=0.7, color=COLOUR[lv.system],
                label=f"{NAME[lv.system]}: mean {x.mean():.1f} m, median {np.median(x):.1f} m")
        ax.axhline(x.mean(), ls="--", lw=1.5, color=COLOUR[lv.system])
    ax.set(xlabel="trial", ylabel="raw DTW path cost (m)", xlim=(-1, mod.n))
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=2)  # below: off the data
    fig.suptitle(f"Figure 6.5{letter}: A_noise = {level:g}; top: ten shapes (grey: the square, +-0.15 m), "
                 "bottom: every trial's DTW, means dashed")
    return _save(fig, folder, f"fig6_5{letter}_dtw_{level:g}".replace(".", "_"))


def fig_3d(folder: Path, lv, number: str) -> list[Path]:
    """6.6 / 6.7: every trial's pen path at one level in 3-D (isometric, frontal and top views, the same
    scale on every axis; XY translated so trial 0 starts at the square's first point, Z relative to it)."""
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    fig = plt.figure(figsize=(13, 8.5))
    gs = fig.add_gridspec(2, 3, hspace=0.35)
    ax3 = fig.add_subplot(gs[:, :2], projection="3d")
    axz = fig.add_subplot(gs[0, 2])
    axy = fig.add_subplot(gs[1, 2])
    tips = lv.tips[: lv.n]
    colours = [f"C{k % 10}" for k in range(len(tips))]
    # one collection per view, rasterised in the PDF: 100 paths of 2001 points each
    ax3.add_collection3d(Line3DCollection(list(tips), colors=colours, linewidths=0.4, rasterized=True))
    axz.add_collection(LineCollection(list(tips[:, :, 1:3]), colors=colours, linewidths=0.4, rasterized=True))
    axy.add_collection(LineCollection(list(tips[:, :, :2]), colors=colours, linewidths=0.4, rasterized=True))
    ax3.set(xlim=(-LIM, LIM), ylim=(-LIM, LIM), zlim=(-LIM, LIM), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)",
            title="isometric view")
    ax3.view_init(elev=35, azim=-135)
    ticks = [-0.1, -0.05, 0.0, 0.05, 0.1]
    ax3.set(xticks=ticks, yticks=ticks, zticks=ticks)
    axz.set(xlim=(-LIM, LIM), ylim=(-LIM, LIM), aspect="equal", xlabel="y (m)", ylabel="z (m)", title="frontal view")
    axy.set(xlim=(-LIM, LIM), ylim=(-LIM, LIM), aspect="equal", xlabel="x (m)", ylabel="y (m)", title="top view")
    fig.suptitle(f"Figure {number}: {NAME[lv.system]}, A_noise = {lv.level:g}, all {lv.n} trials "
                 f"(Z max-delta {lv.z_max_delta_mm[: lv.n].max():.1f} mm)")
    return _save(fig, folder, f"fig{number.replace('.', '_')}_{lv.system}_3d_{lv.level:g}".replace(".", "_"))


def fig_curve(folder: Path, analysis: dict) -> list[Path]:
    """6.8: mean +- standard error against A_noise for both systems, the +10 %-per-step lines from each
    first level's mean (dashed) and Figure 6.8's readings (open symbols)."""
    fig, ax = plt.subplots(figsize=(10, 5))
    for s in analysis["systems"]:
        lv, m, se, _ = curve(analysis, s)
        ax.errorbar(lv, m, se, marker=MARKER[s] if s == "modular" else "s", ms=6, lw=1.5, capsize=3,
                    color=COLOUR[s], label=f"{NAME[s]} (ours, mean +- SE of {analysis['n']} trials)")
        ax.plot(lv, m[0] * (1.0 + (lv - lv[0])), "--", color=COLOUR[s], lw=1.2,
                label=f"{NAME[s]}: first mean +10 % per 0.1")
        th = THESIS_RESULTS["figure_6_8"][s]
        ax.plot(list(th), list(th.values()), ls=":", marker=MARKER[s] if s == "modular" else "s", mfc="none",
                color=COLOUR[s], alpha=0.6, lw=0.8, label=f"{NAME[s]}: thesis Figure 6.8 (read off)")
    ax.set(xlabel="A_noise (noise sigma / 1 nA)", ylabel="raw DTW path cost (m)",
           title="Figure 6.8: average DTW path cost and its standard error against the noise level")
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda i: ("ours" not in labels[i], labels[i]))  # ours first
    ax.legend([handles[i] for i in order], [labels[i] for i in order], fontsize=8, loc="upper left",
              bbox_to_anchor=(1.01, 1.0))  # beside the axes: off the data
    return _save(fig, folder, "fig6_8_dtw_against_noise")


def make_all(result, analysis: dict, folder: str | Path) -> tuple[list[Path], list[str]]:
    """Every chapter-6 figure this run's systems and levels allow, drawn by forked processes
    (:func:`lsmarm.plotting.draw_all`); returns (paths, warnings)."""
    from functools import partial

    from lsmarm.plotting import draw_all

    folder = Path(folder)
    setup = result.experiment.setup
    warnings: list[str] = []
    spec = setup.specs[0]
    jobs = [partial(fig_snr, folder, float(spec.params.v_thresh - spec.params.v_reset[0])),
            partial(fig_joints, folder, setup, analysis)]
    levels = analysis["levels"]
    both = set(analysis["systems"]) == {"modular", "monolithic"}
    if both:
        for letter, want in zip("abc", FIGURE_6_5_LEVELS):
            hit = [a for a in levels if abs(a - want) < 1e-6]
            if hit:
                jobs.append(partial(fig_dtw_level, folder, analysis, hit[0], letter, setup.reference))
            else:
                warnings.append(f"Figure 6.5{letter} skipped: A_noise {want:g} was not run")
    for s, number in (("modular", "6.6"), ("monolithic", "6.7")):
        if s in analysis["systems"]:
            jobs.append(partial(fig_3d, folder, _level(analysis, s, levels[-1]), number))
    jobs.append(partial(fig_curve, folder, analysis))
    return draw_all(jobs), warnings
