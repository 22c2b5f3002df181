"""Chapter 3's figures (thesis numbering; PNG and PDF): the methods figures that come from data (3.3 workspace,
3.4 paths, 3.5 arm poses, 3.6 torques, 3.7 input weights, 3.8 input indices, 3.9/3.11 readout weights and
their histogram, 3.13 generalisation targets) and the results figures 3.15-3.35 (NCE by set and line,
Set B's paths, speed and error over time, firing, STP, the noise x decimation grid and paths, readout
decimation, generalisation, Group 2 and Set K's torques). 3.10/3.12 show Set C's readout trained without the
OLS's noise; 3.14 Set C's readout on open-loop (teacher-forced) trials of its training inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lsmarm.robots.planar2dof import workspace

from .config import LINES, SETS
from .experiment import DT_MS, sem

COLORS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green", 4: "tab:red"}


def _save(fig, folder: Path, name: str) -> list[Path]:
    from lsmarm.plotting import save_figure

    if not any(ax.name == "3d" for ax in fig.axes):
        fig.tight_layout()  # titles clear the tick labels of the panel above
    return save_figure(fig, folder, name, dpi=110)  # (both files cropped to one tight box: one layout pass fewer)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig_workspace(exp, folder):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 5))
    w = workspace(61)
    ax.plot(w[:, 0], w[:, 1], ".", ms=1, color="0.7", label="reachable hand positions")
    for n, t in exp.teachers[500.0].items():
        ax.plot(t.xy[:, 0], t.xy[:, 1], color=COLORS[n], lw=2, label=f"line {n}")
        ax.plot(*t.xy[0], "ko", ms=4)
    ax.set(xlabel="x (m)", ylabel="y (m)", title="Figure 3.3/3.4: workspace and the four lines", aspect="equal")
    ax.legend(fontsize=7)
    return _save(fig, folder, "fig3_03_workspace")


def fig_torques(exp, folder):
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.5))
    for n, t in exp.teachers[500.0].items():
        tt = t.t_ms
        for j in range(2):
            axs[j].plot(tt, t.tau[:, j], color=COLORS[n], label=f"line {n}")
    for j in range(2):
        axs[j].set(xlabel="time (ms)", ylabel=f"torque joint {j + 1} (N m)")
    axs[0].legend(fontsize=7)
    fig.suptitle("Figure 3.6: teacher torques (inverse dynamics, 500 ms)")
    return _save(fig, folder, "fig3_06_torques")


def fig_inputs_readout(exp, result, folder):
    plt = _plt()
    from lsmarm.liquid import brian_era_liquid

    spec = brian_era_liquid(result.config.liquid_seed)
    proj = exp.codes[500.0].projection(spec.inhibitory)
    w = np.zeros(spec.n)
    a = 25  # one input neuron of the first group
    np.add.at(w, proj.post[proj.start[a]:proj.start[a + 1]], proj.weight[proj.start[a]:proj.start[a + 1]])
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.5))
    axs[0].bar(np.arange(spec.n), w, width=1.0)
    axs[0].set(xlabel="liquid neuron index", ylabel="input weight (nA)", title="Figure 3.7: input neuron 25, x_dest")
    s = "C" if "C" in result.config.sets else result.config.sets[0]
    ro = [r for c, r in result.readouts.items() if c.mode == s and c.tag("clean") is None][0]
    for j in range(2):
        axs[1].plot(ro.coef[j], lw=0.6, label=f"torque {j + 1}")
        axs[2].hist(ro.coef[j], bins=60, alpha=0.6, label=f"torque {j + 1}")
    axs[1].set(xlabel="liquid neuron index", ylabel="readout weight (N m)", title=f"Figure 3.9: readout weights, Set {s}")
    axs[2].set(xlabel="readout weight (N m)", ylabel="count", title="Figure 3.11: their histogram")
    axs[1].legend(fontsize=7)
    out = _save(fig, folder, "fig3_07_09_11_weights")
    clean = [r for c, r in result.readouts.items() if c.tag("clean") is not None]
    if clean:
        fig, axs = plt.subplots(1, 2, figsize=(9, 3.5))
        for j in range(2):
            axs[0].plot(clean[0].coef[j], lw=0.6, label=f"torque {j + 1}")
            axs[1].hist(clean[0].coef[j], bins=60, alpha=0.6, label=f"torque {j + 1}")
        axs[0].set(xlabel="liquid neuron index", ylabel="readout weight (N m)",
                   title="Figure 3.10: Set C's readout without the noise")
        axs[1].set(xlabel="readout weight (N m)", ylabel="count", title="Figure 3.12: their histogram")
        axs[0].legend(fontsize=7)
        out += _save(fig, folder, "fig3_10_12_weights_without_noise")
    return out


def fig_training_fit(exp, a, folder):
    """Figure 3.14: left the teacher torques (Figure 3.6), right the readout's outputs on open-loop trials of its
    training inputs (Set C): the mean over the trials (thick) and mean +- SD (thin)."""
    fit = a.get("fit") or {}
    if not fit:
        return []
    plt = _plt()
    fig, axs = plt.subplots(2, 2, figsize=(10, 6), sharex=True, sharey="row")
    trials = min(v.shape[0] for v in fit.values())
    for n, out in fit.items():
        t = exp.teachers[500.0][n]
        T = t.tau.shape[0]
        m, sd = out[:, :T].mean(axis=0), out[:, :T].std(axis=0, ddof=1)
        when = t.t_ms + DT_MS  # the output of step k is the torque of step k + 1 (what it is trained to give)
        for j in range(2):
            axs[j, 0].plot(t.t_ms, t.tau[:, j], color=COLORS[n], lw=1.5, label=f"line {n}")
            axs[j, 1].plot(when, m[:, j], color=COLORS[n], lw=2, label=f"line {n}")
            for b in (m[:, j] - sd[:, j], m[:, j] + sd[:, j]):
                axs[j, 1].plot(when, b, color=COLORS[n], lw=0.5)
    for j in range(2):
        axs[j, 0].set_ylabel(f"torque joint {j + 1} (N m)")
    for i in range(2):
        axs[1, i].set_xlabel("time (ms)")
    axs[0, 0].set_title("teacher torques (Figure 3.6)")
    axs[0, 1].set_title(f"readout outputs, {trials} trials per line: mean, mean +- SD")
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("Figure 3.14: Set C's readout on open-loop (teacher-forced) trials of its training inputs")
    return _save(fig, folder, "fig3_14_training_fit")


def fig_gen_targets(exp, folder):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 5))
    for n, t in exp.teachers[500.0].items():
        ax.plot(t.xy[[0, -1], 0], t.xy[[0, -1], 1], "x--", color=COLORS[n], label=f"line {n}")
    for (n, sg), t in exp.gen_teachers.items():
        ax.plot(t.xy[:, 0], t.xy[:, 1], ":", color=COLORS[n])
        ax.plot(*t.xy[-1], "k.", ms=8)
    ax.set(xlabel="x (m)", ylabel="y (m)", title="Figure 3.13: generalisation targets (+-pi/16)", aspect="equal")
    ax.legend(fontsize=7)
    return _save(fig, folder, "fig3_13_generalisation_targets")


def fig_nce_by_set(a, folder):
    plt = _plt()
    g = a["group1"]
    if not g:
        return []
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.8))
    sets = list(g)
    for i, n in enumerate(LINES):
        v = [g[s]["cells"][(1.0, 0)]["lines"][n] for s in sets]
        axs[0].errorbar(np.arange(len(sets)) + 0.15 * (i - 1.5), [x.mean() for x in v], [sem(x) for x in v], fmt="o",
                        color=COLORS[n], label=f"line {n}", capsize=2)
    allv = [g[s]["cells"][(1.0, 0)]["all"] for s in sets]
    axs[1].errorbar(np.arange(len(sets)), [x.mean() for x in allv], [sem(x) for x in allv], fmt="s", capsize=3)
    for ax, t in zip(axs, ("Figure 3.15: NCE per line", "Figure 3.16: cumulative NCE")):
        ax.set_xticks(np.arange(len(sets)), sets)
        ax.set(xlabel="parameter set", ylabel="NCE (unitless)", title=t + " (1x, intact; mean +- SE)")
    axs[0].legend(fontsize=7)
    return _save(fig, folder, "fig3_15_16_nce_by_set")


def fig_paths(d: dict, teachers: dict, folder, name: str, title: str):
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 4.5))
    for n in d:
        h = d[n]
        t = teachers[n]
        for tr in h[: min(len(h), 50)]:
            axs[0].plot(tr[:, 0], tr[:, 1], color=COLORS.get(n, "0.5"), lw=0.4, alpha=0.5)
        m, e = h.mean(axis=0), h.std(axis=0, ddof=1) / np.sqrt(len(h))
        axs[1].plot(m[:, 0], m[:, 1], color=COLORS.get(n, "0.5"), lw=1.5)
        axs[1].fill_between(m[:, 0], m[:, 1] - e[:, 1], m[:, 1] + e[:, 1], color="r", alpha=0.3)
        for ax in axs:
            ax.plot(t.xy[::25, 0], t.xy[::25, 1], "ko", ms=3, mfc="none")
    for ax, t in zip(axs, ("trials", "mean and standard error")):
        ax.set(xlabel="x (m)", ylabel="y (m)", title=f"{title}: {t}", aspect="equal")
    return _save(fig, folder, name)


def fig_speed_error(d: dict, teachers: dict, folder):
    plt = _plt()
    fig, axs = plt.subplots(2, 4, figsize=(14, 6), sharex=True)
    for i, n in enumerate(LINES):
        t = teachers[n]
        sp = d[n]["speed"]
        tt = np.arange(sp.shape[1]) * DT_MS
        for tr in sp:
            axs[0, i].plot(tt, tr, lw=0.3, alpha=0.5)
        ideal = np.linalg.norm(np.diff(t.xy, axis=0), axis=1) / (DT_MS * 1e-3)
        axs[0, i].plot(tt[::10], ideal[::10], "ks", ms=3)
        axs[0, i].set(ylabel="hand speed (m/s)", title=f"line {n}")
        err = 100 * d[n]["err"]
        te = np.arange(err.shape[1]) * DT_MS
        axs[1, i].plot(te, err.mean(axis=0), "b", lw=2)
        e = err.std(axis=0, ddof=1) / np.sqrt(len(err))
        axs[1, i].plot(te, err.mean(axis=0) + e, "r", lw=0.7)
        axs[1, i].plot(te, err.mean(axis=0) - e, "r", lw=0.7)
        axs[1, i].axvline(250, color="0.6", ls=":")
        axs[1, i].set(xlabel="time (ms)", ylabel="error distance (cm)")
    fig.suptitle("Figure 3.18 (speed) and 3.19 (error distance, mean and SE): Set B")
    return _save(fig, folder, "fig3_18_19_speed_error_setB")


def fig_rates(a, folder):
    plt = _plt()
    ras = a.get("rasters") or {}
    if not ras:
        return []
    fig, axs = plt.subplots(1, 4, figsize=(15, 3.8), sharey=True)
    for i, n in enumerate(LINES):
        if n not in ras:
            continue
        m = ras[n].mean(axis=0)  # (T, N): the fraction of the trials with a spike
        axs[i].imshow(m.T, aspect="auto", cmap="Greys", origin="lower", extent=(0, m.shape[0] * DT_MS, 0, m.shape[1]))
        axs[i].set(xlabel="time (ms)", title=f"line {n} ({ras[n].shape[0]} trials)")
    axs[0].set_ylabel("liquid neuron index")
    fig.suptitle("Figure 3.20: averaged spikes, Set B (1x, intact)")
    out = _save(fig, folder, "fig3_20_spikes_setB")
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.6))
    for s, d in a["group1"].items():
        axs[0].plot(np.arange(d["rate"].size) * DT_MS, d["rate"], lw=1, label=f"Set {s}")
    axs[0].set(xlabel="time (ms)", ylabel="firing rate per neuron (Hz)",
               title="liquid population rate (1x, intact; mean over trials)")
    axs[0].legend(fontsize=6, ncol=2)
    if "B" in a["group1"]:
        k = a["group1"]["B"]["dips"]
        if k.size >= 2:
            f = 1000.0 / (DT_MS * np.diff(k))
            axs[1].plot(DT_MS * (k[:-1] + k[1:]) / 2, f, "bs-", ms=4, label="Set B: 1 / interval between dips")
        axs[1].axhline(16, color="k", ls=":", label="thesis: ~16 Hz")
        axs[1].set_ylim(bottom=0)
        axs[1].set(xlabel="time (ms, midpoint of the interval)", ylabel="dip frequency (Hz)",
                   title="the white lines' frequency (Figure 3.20)")
        axs[1].legend(fontsize=7)
    return out + _save(fig, folder, "fig3_20b_rates_by_set")


def fig_grid(a, config, folder):
    plt = _plt()
    g = a["group1"]
    if not g:
        return []
    X, K = config.noise_levels, config.kill_levels
    fig, axs = plt.subplots(len(K), len(X), figsize=(3.2 * len(X), 2.6 * len(K)), squeeze=False, sharey=True)
    sets = list(g)
    for i, k in enumerate(K):
        for j, x in enumerate(X):
            v = [g[s]["cells"][(float(x), int(k))]["all"] for s in sets]
            axs[i, j].errorbar(np.arange(len(sets)), [u.mean() for u in v], [sem(u) for u in v], fmt="bs", capsize=2)
            axs[i, j].set_xticks(np.arange(len(sets)), sets)
            axs[i, j].set_title(f"noise {x:g}x, {k} killed", fontsize=9)
            if j == 0:
                axs[i, j].set_ylabel("cumulative NCE")
            if i == len(K) - 1:
                axs[i, j].set_xlabel("parameter set")
    fig.suptitle("Figure 3.22: noise x decimation (mean +- SE)")
    return _save(fig, folder, "fig3_22_noise_decimation")


def fig_bars(groups: dict, folder, name: str, title: str, xlabel: str):
    plt = _plt()
    if not groups:
        return []
    fig, ax = plt.subplots(figsize=(6, 3.6))
    keys = list(groups)
    ax.errorbar(np.arange(len(keys)), [groups[k].mean() for k in keys], [sem(groups[k]) for k in keys], fmt="bs",
                capsize=3)
    ax.set_xticks(np.arange(len(keys)), [str(k) for k in keys])
    ax.set(xlabel=xlabel, ylabel="cumulative NCE (unitless)", title=title)
    return _save(fig, folder, name)


def fig_arm_poses(exp, folder):
    """Figure 3.5: the arm along each line (every 50 ms)."""
    plt = _plt()
    from lsmarm.robots.planar2dof import elbow_position, forward_kinematics

    fig, ax = plt.subplots(figsize=(5, 5))
    for n, t in exp.teachers[500.0].items():
        for q in t.q[::25]:
            e, h = elbow_position(q), forward_kinematics(q)
            ax.plot([0, e[0], h[0]], [0, e[1], h[1]], "-o", color=COLORS[n], lw=0.8, ms=2, alpha=0.7)
    ax.set(xlabel="x (m)", ylabel="y (m)", title="Figure 3.5: arm poses along the lines (every 50 ms)", aspect="equal")
    return _save(fig, folder, "fig3_05_arm_poses")


def fig_input_indices(exp, result, folder):
    """Figure 3.8: where the inputs land in the liquid (excitatory neurons of each group's slice)."""
    plt = _plt()
    from lsmarm.liquid import brian_era_liquid

    spec = brian_era_liquid(result.config.liquid_seed)
    proj = exp.codes[500.0].projection(spec.inhibitory)
    fig = plt.figure(figsize=(7, 4.5))
    ax = fig.add_subplot(projection="3d")
    pos = spec.positions
    for g in range(6):
        a, b = proj.start[g * 50], proj.start[(g + 1) * 50]
        tgt = np.unique(proj.post[a:b])
        ax.scatter(*pos[tgt].T, s=6, label=exp.codes[500.0].names[g])
    ax.set(xlabel="x (grid)", ylabel="y (grid)", zlabel="z (grid)", title="Figure 3.8: neurons receiving each input group")
    ax.legend(fontsize=6)
    return _save(fig, folder, "fig3_08_input_indices")


def fig_per_line(groups: dict, folder, name: str, title: str):
    """NCE per line (or generalisation line) for each set: mean +- SE."""
    plt = _plt()
    if not groups:
        return []
    fig, ax = plt.subplots(figsize=(8, 3.6))
    sets = list(groups)
    keys = list(next(iter(groups.values())))
    for i, k in enumerate(keys):
        v = [groups[s][k] for s in sets]
        ax.errorbar(np.arange(len(sets)) + 0.8 * (i / max(len(keys) - 1, 1) - 0.5) * 0.8, [x.mean() for x in v],
                    [sem(x) for x in v], fmt="o", capsize=2, ms=3, label=str(k))
    ax.set_xticks(np.arange(len(sets)), sets)
    ax.set(xlabel="parameter set", ylabel="NCE (unitless)", title=title)
    ax.legend(fontsize=6, ncol=4)
    return _save(fig, folder, name)


def fig_decimation_paths(result, a, folder):
    """Figures 3.23 (Set B's mean paths by killed neurons, 1x) and 3.24 (the noise x decimation diagonal)."""
    from .experiment import field

    cfg = result.config
    exp = result.experiment
    if "B" not in a["group1"]:
        return []
    plt = _plt()
    out = []
    diag = list(zip(cfg.noise_levels, cfg.kill_levels))
    for name, cells, title in (("fig3_23_paths_decimation_setB", [(1.0, k) for k in cfg.kill_levels],
                                "Figure 3.23: Set B by killed neurons (1x)"),
                               ("fig3_24_paths_diagonal_setB", diag, "Figure 3.24: Set B, noise x decimation diagonal")):
        fig, axs = plt.subplots(1, len(cells), figsize=(4 * len(cells), 4), squeeze=False)
        for ax, (x, k) in zip(axs[0], cells):
            for n in LINES:
                h = field(result, "hand", shape=f"line{n}", mode="B", noise=float(x), kill=int(k))
                m = h.mean(axis=0)
                e = h.std(axis=0, ddof=1) / np.sqrt(len(h))
                ax.plot(m[:, 0], m[:, 1], "b", lw=1.2)
                ax.fill_between(m[:, 0], m[:, 1] - e[:, 1], m[:, 1] + e[:, 1], color="r", alpha=0.3)
                t = exp.teachers[500.0][n]
                ax.plot(t.xy[::25, 0], t.xy[::25, 1], "ko", ms=3, mfc="none")
            ax.set(xlabel="x (m)", ylabel="y (m)", title=f"{x:g}x, {k} killed", aspect="equal")
        fig.suptitle(title)
        out += _save(fig, folder, name)
    return out


def fig_torques_set(a, exp, s: str, folder):
    """Figure 3.34: the torques a Group-2 set generated in its tests, against the teacher's."""
    plt = _plt()
    if s not in a["group2"]:
        return []
    fig, axs = plt.subplots(2, 4, figsize=(14, 5.5), sharex=True)
    for i, n in enumerate(LINES):
        tq = a["group2"][s]["torque"][n]
        t = exp.teachers[SETS[s].mt_ms][n]
        tt = np.arange(tq.shape[1]) * DT_MS
        for j in range(2):
            for tr in tq:
                axs[j, i].plot(tt, tr[:, j], lw=0.6)
            axs[j, i].plot(t.t_ms, t.tau[:, j], "k--", lw=1)
            axs[j, i].set(ylabel=f"torque {j + 1} (N m)", title=f"line {n}" if j == 0 else "")
        axs[1, i].set_xlabel("time (ms)")
    fig.suptitle(f"Figure 3.34: Set {s}'s test torques (dashed: teacher)")
    return _save(fig, folder, f"fig3_34_torques_set{s}")


def make_all(result, a: dict, folder: Path) -> list[Path]:
    exp = result.experiment
    cfg = result.config
    folder = Path(folder)
    out = []
    if 500.0 in exp.teachers:
        out += fig_workspace(exp, folder) + fig_torques(exp, folder) + fig_gen_targets(exp, folder)
        out += fig_inputs_readout(exp, result, folder) + fig_training_fit(exp, a, folder)
        out += fig_arm_poses(exp, folder) + fig_input_indices(exp, result, folder)
    out += fig_nce_by_set(a, folder)
    stp = {s: {"cumulative": a["group1"][s]["cells"][(1.0, 0)]["all"]} for s in ("C", "D", "H", "I") if s in a["group1"]}
    out += fig_per_line(stp, folder, "fig3_21_stp", "Figure 3.21: STP on (C, H) and off (D, I), cumulative NCE")
    out += fig_decimation_paths(result, a, folder)
    out += fig_per_line({s: v["lines"] for s, v in a["gen"].items()}, folder, "fig3_27_generalisation_lines",
                        "Figure 3.27: generalisation NCE per line")
    out += fig_per_line({s: v["lines"] for s, v in a["group2"].items()}, folder, "fig3_31_group2_lines",
                        "Figure 3.31: Group 2 NCE per line")
    out += fig_torques_set(a, exp, "K", folder)
    if "B" in a["group1"]:
        d = a["group1"]["B"]["intact"]
        out += fig_paths({n: d[n]["hand"] for n in LINES}, exp.teachers[500.0], folder, "fig3_17_paths_setB",
                         "Figure 3.17, Set B")
        out += fig_speed_error(d, exp.teachers[500.0], folder)
    out += fig_rates(a, folder) + fig_grid(a, cfg, folder)
    out += fig_bars({r: v["all"] for r, v in a["readout"].items()}, folder, "fig3_25_readout_decimation",
                    "Figure 3.25: Set A, zeroed readout weights", "zeroed readout weights")
    out += fig_bars({s: v["all"] for s, v in a["gen"].items()}, folder, "fig3_26_generalisation",
                    "Figure 3.26: generalisation (8 lines)", "parameter set")
    for s in ("C", "F"):
        if s in a["gen"]:
            out += fig_paths(a["gen"][s]["hand"], {k: exp.gen_teachers[(int(k[3]), 1 if k[4] == "p" else -1)]
                                                   for k in a["gen"][s]["hand"]},
                             folder, f"fig3_{28 if s == 'C' else 29}_generalisation_set{s}",
                             f"Figure 3.{28 if s == 'C' else 29}, Set {s}")
    out += fig_bars({s: v["all"] for s, v in a["group2"].items()}, folder, "fig3_30_group2", "Figure 3.30: Group 2",
                    "parameter set")
    for s, num in (("K", 32), ("J", 33), ("M", 35)):
        if s in a["group2"]:
            out += fig_paths(a["group2"][s]["hand"], exp.teachers[SETS[s].mt_ms], folder, f"fig3_{num}_paths_set{s}",
                             f"Figure 3.{num}, Set {s}")
    return out
