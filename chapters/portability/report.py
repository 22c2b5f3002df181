"""The portability study's report: rows (a)-(d), Welch tests, the 10 % goal, the membrane error of the
emulator against the float model and the emulator's counters (figures/spinnaker/report.{md,json})."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from lsmarm.experiment import Outputs, RunResult

from .experiment import GOAL, ROWS


def row_costs(result: RunResult) -> dict:
    """Per row: raw DTW (m) of every test trial, the tips, the DTW offset, the summed emulator counters,
    each liquid's training R^2 and the readouts."""
    from lsmarm.metrics import dtw
    from lsmarm.robots.baxter import pen_tip

    rows = {}
    for row, part in result.parts.items():
        setup = part.experiment.shapes["square"]
        offset = setup.reference[0] - np.asarray(pen_tip(setup.teacher[0]))[:2]
        tests = part.test(shape="square", mode="parallel")
        tips = np.stack([tests[t]["tip"] for t in sorted(tests)])
        costs = np.array([dtw(setup.reference, tip[:, :2] + offset) for tip in tips])
        counters = None
        if "spikes" in tests[0]:
            counters = {k: np.stack([tests[t][k] for t in sorted(tests)]).sum(0) for k in ("saturations", "wraps", "spikes")}
        rows[row] = {"dtw": costs, "tips": tips, "offset": offset, "counters": counters,
                     "r2": [np.asarray(r.fit["r2"]).tolist() for r in part.readouts.values()],
                     "readouts": [r.pair() for r in part.readouts.values()]}
    return rows


def analyse(rows: dict) -> dict:
    """Summaries (mean, 95 % interval), Welch tests between rows and the 10 % goal for (c) vs (b)."""
    from lsmarm.metrics import summarise, welch

    summ = {r: dataclasses.asdict(summarise(v["dtw"])) for r, v in rows.items()}
    tests = {}
    for a, b in (("a", "b"), ("b", "c"), ("c", "d"), ("b", "d"), ("a", "d")):
        w = welch(rows[a]["dtw"], rows[b]["dtw"])
        tests[f"{a}-{b}"] = dataclasses.asdict(w)
    mb, mc = summ["b"]["mean"], summ["c"]["mean"]
    rel = (mc - mb) / mb
    return {"summary": summ, "welch": tests, "goal": {"c_vs_b_relative": rel, "within_10_percent": bool(abs(rel) <= GOAL)}}


def write_report(result: RunResult, folder: str | Path) -> tuple[Path, Path]:
    """report.md, report.json and squares.png (and .pdf) into ``folder``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lsmarm.plotting import save_figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rows = row_costs(result)
    an = analyse(rows)
    quick = result.config.quick
    ref = result.parts["a"].experiment.shapes["square"].reference
    fig, axs = plt.subplots(1, 4, figsize=(16, 4.4), sharex=True, sharey=True)
    for ax, (r, v) in zip(axs, rows.items()):
        for tip in v["tips"]:
            xy = tip[:, :2] + v["offset"]
            ax.plot(xy[:, 0], xy[:, 1], lw=0.6, alpha=0.6)
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.2, label="reference")
        s = an["summary"][r]
        ax.set_title(f"{ROWS[r]['label']}\nDTW {s['mean']:.1f} m [{s['ci_low']:.1f}, {s['ci_high']:.1f}]", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    axs[0].set_ylabel("y (m)")
    fig.tight_layout()
    save_figure(fig, folder, "squares", dpi=120)
    js = {"analysis": an, "membrane_error_c_vs_b": result.extras["membrane"],
          "dtw": {r: v["dtw"].tolist() for r, v in rows.items()},
          "counters": {r: (None if v["counters"] is None else {k: np.asarray(x).tolist() for k, x in v["counters"].items()})
                       for r, v in rows.items()},
          "training_r2": {r: v["r2"] for r, v in rows.items()}, "quick": quick,
          "seconds": result.seconds}
    jpath = folder / "report.json"
    jpath.write_text(json.dumps(js, indent=1, default=lambda o: np.asarray(o).tolist()) + "\n")
    from spinnaker.description import BEE_DIFFERENCES

    L = ["# SpiNNaker portability study: the chapter-5 square, five liquids, parallel mode", ""]
    if quick:
        L += ["**Quick run** (reduced training and trial counts): not the study's numbers.", ""]
    n = len(next(iter(rows.values()))["dtw"])
    L += [f"{n} closed-loop trials of 2000 steps per row; raw DTW in metres (thesis section 2.3.7).", "",
          "| row | mean DTW (m) | 95 % interval | median |", "|---|---|---|---|"]
    for r in rows:
        s = an["summary"][r]
        L.append(f"| {ROWS[r]['label']} | {s['mean']:.2f} | [{s['ci_low']:.2f}, {s['ci_high']:.2f}] | {s['median']:.2f} |")
    L += ["", "Welch tests (t, p):", ""]
    for k, w in an["welch"].items():
        L.append(f"- {k}: t = {w['t']:.2f}, p = {w['p']:.3g}")
    g = an["goal"]
    L += ["", f"**Goal** (c) within 10 % of (b) in mean DTW: (c) - (b) = {100 * g['c_vs_b_relative']:+.1f} % -> "
          f"{'met' if g['within_10_percent'] else 'NOT met'}.", ""]
    m = result.extras["membrane"]
    L += ["## Membrane error of (c) against (b)", "",
          f"One teacher-forced trial of liquid 0 with identical inputs, noise and constants: largest |dv| before "
          f"the first spike difference (tick {m['first_spike_difference_tick']}) {m['max_abs_mV_before_first_difference']:.4f} mV; "
          f"over the whole trial {m['max_abs_mV']:.2f} mV (after the rasters diverge a spike in one and not the "
          f"other differs by a reset); spike agreement {100 * m['spike_agreement']:.2f} %; rates (b) {m['rate_b_Hz']:.1f} Hz, "
          f"(c) {m['rate_c_Hz']:.1f} Hz.", ""]
    L += ["## Emulator counters (summed over trials and liquids, per core)", ""]
    for r, v in rows.items():
        if v["counters"] is not None:
            L.append(f"- {ROWS[r]['label']}: saturations {np.asarray(v['counters']['saturations']).sum(0).tolist()}, "
                     f"wraps {np.asarray(v['counters']['wraps']).sum(0).tolist()}, spikes {np.asarray(v['counters']['spikes']).sum(0).tolist()}")
    L += ["", "![squares](squares.png)", "", "## Bee -> SpiNNaker differences", ""]
    L += [f"- {s}" for s in BEE_DIFFERENCES]
    mpath = folder / "report.md"
    mpath.write_text("\n".join(L) + "\n")
    return mpath, jpath


def outputs(result: RunResult, folder: Path, figures: bool = True) -> Outputs:
    """The study's report and figure; the lines the command prints."""
    md, js = write_report(result, folder)
    an = analyse(row_costs(result))
    res = Outputs(files=[md, js])
    for r, s in an["summary"].items():
        res.lines.append(f"{ROWS[r]['label']:50s} DTW {s['mean']:7.2f} m [{s['ci_low']:.2f}, {s['ci_high']:.2f}]")
    res.lines.append(f"(c) vs (b): {100 * an['goal']['c_vs_b_relative']:+.1f} %; report {md}; {result.seconds:.0f} s")
    return res
