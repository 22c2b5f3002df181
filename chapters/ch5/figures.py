"""Chapter 5 figures, named after the thesis's (PNG + PDF in figures/ch5/).

5.4 shapes; 5.5 triangle joints and X/Y; 5.6 input normalisation; 5.7-5.12 overlaid trials;
5.13-5.18 X and Y against time; 5.19-5.21 trials and their DTW costs; 5.22-5.27 Z against time;
``baxter_square`` a rendered image of Baxter having drawn the best parallel square.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lsmarm.encoding import normalise  # noqa: E402
from lsmarm.plotting import save_figure  # noqa: E402
from lsmarm.tasks import shape_path  # noqa: E402

from .experiment import MODES  # noqa: E402

DT_S = 0.002
COLOURS = {"square": "tab:green", "circle": "tab:blue", "triangle": "tab:red"}
OVERLAY = {("square", "parallel"): "5.7", ("square", "serial"): "5.8", ("triangle", "parallel"): "5.9",
           ("triangle", "serial"): "5.10", ("circle", "parallel"): "5.11", ("circle", "serial"): "5.12"}
XY_TIME = {("square", "parallel"): "5.13", ("square", "serial"): "5.14", ("circle", "parallel"): "5.15",
           ("circle", "serial"): "5.16", ("triangle", "parallel"): "5.17", ("triangle", "serial"): "5.18"}
DTW_FIG = {"square": "5.19", "circle": "5.20", "triangle": "5.21"}
Z_TIME = {("square", "parallel"): "5.22", ("square", "serial"): "5.23", ("circle", "parallel"): "5.24",
          ("circle", "serial"): "5.25", ("triangle", "parallel"): "5.26", ("triangle", "serial"): "5.27"}
MODE_LABEL = {"parallel": "parallel (five liquids, shared feedback)", "serial": "serial (averaged copies)"}


def _save(fig, folder: Path, name: str) -> list[Path]:
    from matplotlib.ticker import MaxNLocator

    for ax in fig.axes:
        if ax.get_xlabel().startswith("X (m)"):
            ax.xaxis.set_major_locator(MaxNLocator(5))
    return save_figure(fig, folder, name, dpi=120)


def fig_shapes(folder: Path) -> list[Path]:
    """5.4: the three shapes (m)."""
    fig, ax = plt.subplots(figsize=(5, 5))
    for s in ("square", "circle", "triangle"):
        p = shape_path(s)[::5]  # every fifth sample (10 ms apart): the dots' spacing shows the velocity profile
        ax.plot(p[:, 0], p[:, 1], ".", ms=3, color=COLOURS[s], label=s)
    ax.set(xlabel="X (m)", ylabel="Y (m)", title="Figure 5.4: shapes taught to the robot (every 10 ms)",
           aspect="equal")
    ax.legend(loc="center")
    return _save(fig, folder, "fig5_4_shapes")


def fig_triangle_teacher(folder: Path, setup) -> list[Path]:
    """5.5: the triangle's X and Y and joints S0, S1, E1, W1 against time."""
    p = shape_path("triangle")[: setup.teacher.shape[0]]
    t = np.arange(p.shape[0]) * DT_S
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    axes[0].plot(t, p[:, 0], label="X")
    axes[0].plot(t, p[:, 1], label="Y")
    axes[0].set(ylabel="position (m)", title="Figure 5.5: triangle, Cartesian and joint trajectories")
    axes[0].legend()
    for j, name in enumerate(("S0", "S1", "E1", "W1")):
        axes[1].plot(t, setup.teacher[:, j], label=name)
    axes[1].set(xlabel="time (s)", ylabel="joint angle (rad)")
    axes[1].legend(ncol=4)
    return _save(fig, folder, "fig5_5_triangle_joints")


def fig_normalisation(folder: Path, setup) -> list[Path]:
    """5.6: the triangle's joints before normalisation (rad) and as the input neurons that encode them
    (indices 0-149 of each joint's grid), as the thesis's Figure 5.6 shows them."""
    from lsmarm.encoding import baxter_code

    code = baxter_code()
    t = np.arange(setup.teacher.shape[0]) * DT_S
    idx = code.indices(normalise(setup.teacher, setup.bias, setup.span)) % code.group_size
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for j, name in enumerate(("S0", "S1", "E1", "W1")):
        axes[0].plot(t, setup.teacher[:, j], label=name)
        axes[1].plot(t, idx[:, j], label=name)
    axes[0].set(xlabel="time (s)", ylabel="joint angle (rad)", title="raw")
    axes[1].set(xlabel="time (s)", ylabel="input neuron index (0-149)", title="normalised and encoded", ylim=(-5, 154))
    axes[1].legend(ncol=2)
    fig.suptitle(f"Figure 5.6: input normalisation ({setup.shape})")
    return _save(fig, folder, "fig5_6_normalisation")


def fig_overlay(folder: Path, shape: str, mode: str, setup, a) -> list[Path]:
    """5.7-5.12: every trial's pen XY overlaid on the shape."""
    fig, ax = plt.subplots(figsize=(5, 5))
    for k, tip in enumerate(a["tips"][mode]):
        xy = tip[:, :2] + a["offset"]
        ax.plot(xy[:, 0], xy[:, 1], lw=0.8, color=f"C{k % 10}", label=f"trial {k}")
    ax.plot(setup.reference[:, 0], setup.reference[:, 1], "k--", lw=1.5, label="original")
    num = OVERLAY[(shape, mode)]
    ax.set(xlabel="X (m)", ylabel="Y (m)", aspect="equal", title=f"Figure {num}: {shape}, {MODE_LABEL[mode]}")
    ax.legend(fontsize=6, ncol=6, loc="upper center", bbox_to_anchor=(0.5, -0.14))  # below the axes: it never
    # covers a trial
    return _save(fig, folder, f"fig{num.replace('.', '_')}_{shape}_{mode}_overlay")


def fig_xy_time(folder: Path, shape: str, mode: str, setup, a) -> list[Path]:
    """5.13-5.18: X and Y against time for every trial."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for k, tip in enumerate(a["tips"][mode]):
        xy = tip[:, :2] + a["offset"]
        t = np.arange(xy.shape[0]) * DT_S
        axes[0].plot(t, xy[:, 0], lw=0.7, color=f"C{k % 10}", label=f"trial {k}")
        axes[1].plot(t, xy[:, 1], lw=0.7, color=f"C{k % 10}")
    tr = np.arange(setup.reference.shape[0]) * DT_S
    axes[0].plot(tr, setup.reference[:, 0], "k--")
    axes[1].plot(tr, setup.reference[:, 1], "k--")
    num = XY_TIME[(shape, mode)]
    axes[0].set(ylabel="X (m)", title=f"Figure {num}: {shape}, {MODE_LABEL[mode]}")
    axes[1].set(ylabel="Y (m)", xlabel="time (s)")
    axes[1].legend(*axes[0].get_legend_handles_labels(), fontsize=6, ncol=6, loc="upper center",
                   bbox_to_anchor=(0.5, -0.3))  # trial k: the same
    # colour as in the overlay figure
    return _save(fig, folder, f"fig{num.replace('.', '_')}_{shape}_{mode}_xy_time")


def fig_dtw(folder: Path, shape: str, setup, a) -> list[Path]:
    """5.19-5.21: all trials (top) and their normalised DTW costs (bottom)."""
    fig, axes = plt.subplots(2, 1, figsize=(6, 8), gridspec_kw={"height_ratios": [2, 1]})
    styles = {"parallel": dict(color="tab:blue", ls=":", marker="o"), "serial": dict(color="tab:red", ls="--", marker="s")}
    for m in MODES:
        for tip in a["tips"][m]:
            xy = tip[:, :2] + a["offset"]
            axes[0].plot(xy[:, 0], xy[:, 1], color=styles[m]["color"], lw=0.6, alpha=0.7)
        axes[1].plot(np.arange(len(a["norm"][m])), a["norm"][m], ms=4,
                     label=f"{m}: mean {np.mean(a['norm'][m]):.2f}", **styles[m])
    axes[0].plot(setup.reference[:, 0], setup.reference[:, 1], "k--", lw=1.5)
    axes[0].set(xlabel="X (m)", ylabel="Y (m)", aspect="equal",
                title=f"Figure {DTW_FIG[shape]}: {shape}, all trials (blue parallel, red serial)")
    axes[1].set(xlabel="trial", ylabel="normalised DTW cost (1)")
    axes[1].legend()
    return _save(fig, folder, f"fig{DTW_FIG[shape].replace('.', '_')}_{shape}_dtw")


def fig_z(folder: Path, shape: str, mode: str, a) -> list[Path]:
    """5.22-5.27: pen height against time with the original height and the max / min reached."""
    fig, ax = plt.subplots(figsize=(7, 4))
    z = 1000.0 * a["tips"][mode][:, :, 2]
    t = np.arange(z.shape[1]) * DT_S
    for row in z:
        ax.plot(t, row, lw=0.7)
    z0 = 1000.0 * a["z0"]
    ax.axhline(z0, ls="--", c="k", label=f"Z original {z0:.2f} mm")
    ax.axhline(z.max(), ls=":", c="gray", label=f"Z max {z.max():.2f} mm")
    ax.axhline(z.min(), ls=":", c="gray", label=f"Z min {z.min():.2f} mm")
    num = Z_TIME[(shape, mode)]
    ax.set(xlabel="time (s)", ylabel="pen tip Z (mm)", title=f"Figure {num}: {shape}, {MODE_LABEL[mode]}")
    ax.legend(fontsize=7)
    return _save(fig, folder, f"fig{num.replace('.', '_')}_{shape}_{mode}_z")


def fig_baxter_render(folder: Path, result, a) -> list[Path]:
    """A rendered image of Baxter having drawn the best parallel square (needs offscreen GL)."""
    from lsmarm.robots import render

    best = int(np.argmin(a["square"]["raw"]["parallel"]))
    trial = list(result.test(shape="square", mode="parallel").values())[best]
    img = render.render_baxter(trial["command"][-1], ink=trial["tip"], width=800, height=600)
    fig, ax = plt.subplots(figsize=(8, 6))
    ax.imshow(img)
    ax.set_axis_off()
    ax.set_title(f"Baxter after drawing the square (parallel trial {best}, ink = pen tip by FK)")
    return _save(fig, folder, "baxter_square_parallel")


def _baxter_render_or_warning(folder: Path, result, a) -> list:
    """:func:`fig_baxter_render`'s paths, or (offscreen GL is optional) a one-element list holding the warning
    that says why it was skipped, instead of failing the chapter."""
    try:
        return fig_baxter_render(folder, result, a)
    except Exception as e:
        return [f"Baxter rendering skipped: {type(e).__name__}: {e}"]


def _one(job) -> list:
    return [("also", job())]


def make_all(result, analysis: dict, folder: str | Path, also=()) -> tuple[list[Path], list[str], list]:
    """Every chapter-5 figure this run's shapes allow, drawn by forked processes
    (:func:`lsmarm.plotting.draw_all`; the Baxter rendering, the longest, first), and the jobs ``also``
    (callables, e.g. the MuJoCo replay) in the same pool; returns (paths, warnings, the results of ``also``)."""
    from functools import partial

    from lsmarm.plotting import draw_all

    folder = Path(folder)
    shapes = result.experiment.shapes
    jobs = [partial(_baxter_render_or_warning, folder, result, analysis)] if "square" in analysis else []
    jobs += [partial(_one, job) for job in also]
    jobs.append(partial(fig_shapes, folder))
    if "triangle" in shapes:
        jobs.append(partial(fig_triangle_teacher, folder, shapes["triangle"]))
    jobs.append(partial(fig_normalisation, folder,
                        shapes["triangle"] if "triangle" in shapes else shapes[next(iter(shapes))]))
    for shape, a in analysis.items():
        for m in MODES:
            jobs += [partial(fig_overlay, folder, shape, m, shapes[shape], a),
                     partial(fig_xy_time, folder, shape, m, shapes[shape], a), partial(fig_z, folder, shape, m, a)]
        jobs.append(partial(fig_dtw, folder, shape, shapes[shape], a))
    done = draw_all(jobs)
    others = [x[1] for x in done if isinstance(x, tuple) and x[:1] == ("also",)]
    done = [x for x in done if not isinstance(x, tuple)]
    return [p for p in done if not isinstance(p, str)], [w for w in done if isinstance(w, str)], others
