"""The portability study's report (figures/spinnaker/report.{md,json}): per row the raw DTW; per float /
fixed-point pair and per condition a paired equivalence test at +-10 % (TOST on the per-pair log
ratio, :func:`chapters.reporting.equivalence_row`) and the divergence rate; the membrane error of the
emulator against the float model, the emulator's counters and the resource table of the square
controller on the machine."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from chapters.reporting import Row, equivalence_row, wilson_interval, write_report
from lsmarm.experiment import Outputs, RunResult

from .experiment import CONDITIONS, GOAL, PAIRS, ROWS


def row_costs(result: RunResult) -> dict:
    """Per row: raw DTW (m) of every test trial, the tips, the DTW offset, the summed emulator counters,
    the lost packets, each liquid's training R^2 and the readouts."""
    from lsmarm.metrics import dtw
    from lsmarm.robots.baxter import pen_tip

    rows = {}
    for row, part in result.parts.items():
        setup = part.experiment.shapes["square"]
        offset = setup.reference[0] - np.asarray(pen_tip(setup.teacher[0]))[:2]
        tests = part.test(shape="square", mode="parallel")
        order = sorted(tests)
        tips = np.stack([tests[t]["tip"] for t in order])
        costs = np.array([dtw(setup.reference, tip[:, :2] + offset) for tip in tips])
        counters = None
        if "spikes" in tests[order[0]]:
            counters = {k: np.stack([tests[t][k] for t in order]).sum(0) for k in ("saturations", "wraps", "spikes")}
        lost = np.stack([tests[t]["lost"] for t in order]).sum(0) if "lost" in tests[order[0]] else None
        rows[row] = {"dtw": costs, "tips": tips, "offset": offset, "counters": counters, "lost": lost,
                     "r2": [np.asarray(r.fit["r2"]).tolist() for r in part.readouts.values() if r.fit],
                     "readouts": [r.pair() for r in part.readouts.values()]}
    return rows


def divergence(tips_a: np.ndarray, tips_b: np.ndarray, threshold_mm: float) -> dict:
    """Pairs of trials whose pen-tip paths (XY) are ever more than ``threshold_mm`` apart at the same
    step: per pair the largest distance (mm) and the first step beyond the threshold (-1: none)."""
    d = 1000.0 * np.linalg.norm(tips_a[:, :, :2] - tips_b[:, :, :2], axis=2)  # (trials, steps) mm
    over = d > threshold_mm
    first = np.where(over.any(axis=1), over.argmax(axis=1), -1)
    k, n = int(over.any(axis=1).sum()), int(d.shape[0])
    lo, hi = wilson_interval(k, n)
    return {"max_mm": d.max(axis=1), "first_step": first, "diverged": over.any(axis=1), "k": k, "n": n,
            "rate": k / n, "interval": (lo, hi), "threshold_mm": float(threshold_mm)}


def analyse(rows: dict, config) -> dict:
    """Per row the summary; per pair and condition the equivalence row and the divergence."""
    from lsmarm.metrics import summarise

    summ = {r: dataclasses.asdict(summarise(v["dtw"])) for r, v in rows.items()}
    pairs = {}
    for ref, new, what in PAIRS + CONDITIONS:
        if ref not in rows or new not in rows:
            continue
        a, b = rows[ref], rows[new]
        div = divergence(a["tips"], b["tips"], config.divergence_mm)
        same = ~div["diverged"]
        definition = (f"paired trials k of ({ref}) and ({new}) (same seeds, constants and noise); what differs: {what}; "
                      f"diverged: pen tips ever > {config.divergence_mm:g} mm apart: {div['k']} of {div['n']}")
        extra = {"divergence": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in div.items()}}
        if same.sum() >= 2:
            extra["ratio_mean_undiverged"] = float(np.mean(b["dtw"][same]) / np.mean(a["dtw"][same]))
        row = equivalence_row(f"DTW ({new}) / ({ref}): {what}", a["dtw"], b["dtw"], GOAL, definition=definition,
                              seed=config.seed, **extra)
        pairs[(ref, new)] = {"row": row, "divergence": div, "what": what,
                             "mean_ratio": float(np.mean(b["dtw"]) / np.mean(a["dtw"]))}
    return {"summary": summ, "pairs": pairs}


def _squares(rows: dict, an: dict, ref: np.ndarray, folder: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lsmarm.plotting import save_figure

    names = list(rows)
    cols = min(5, len(names))
    nr = -(-len(names) // cols)
    fig, axs = plt.subplots(nr, cols, figsize=(3.2 * cols, 3.3 * nr), sharex=True, sharey=True, squeeze=False)
    for ax in axs.flat[len(names):]:
        ax.axis("off")
    for ax, r in zip(axs.flat, names):
        v = rows[r]
        for tip in v["tips"][:20]:
            xy = tip[:, :2] + v["offset"]
            ax.plot(xy[:, 0], xy[:, 1], lw=0.5, alpha=0.6)
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.0)
        s = an["summary"][r]
        ax.set_title(f"{r}: DTW {s['mean']:.1f} m [{s['ci_low']:.1f}, {s['ci_high']:.1f}]", fontsize=8)
        ax.set_aspect("equal")
    fig.tight_layout()
    save_figure(fig, folder, "squares", dpi=110)


def resource_trial(result: RunResult) -> tuple:
    """One closed-loop trial of the square controller with (b)'s readouts on the emulator (trial seed
    ``child_seeds(root, 5)``), its rasters and sent inputs, and its description: for the resource table."""
    from lsmarm import backends
    from lsmarm.backends import ClosedLoopTask, TrialSetup
    from lsmarm.experiment import child_seeds
    from spinnaker.export import describe

    part = result.parts.get("c") or next(iter(result.parts.values()))
    exp = part.experiment
    setup = exp.shapes["square"]
    ros = [r.pair() for r in part.readouts.values()]
    task = ClosedLoopTask(code=exp.code, readouts=ros, bias=setup.bias, range_=setup.span, start=setup.teacher[0],
                          steps=exp.config.steps, mode="parallel")
    seeds = child_seeds(result.config.seed, len(setup.specs))
    res = backends.get("spinnaker").closed_loop(setup.specs, task, [TrialSetup(seed=s) for s in seeds],
                                                record_inputs=True, record_spikes=True)
    desc = describe(setup.specs, exp.code, noise_sigma=exp.config.noise_sigma)
    return desc, res.spikes, [res.extras["inputs"][:, k] for k in range(len(setup.specs))]


def write_study_report(result: RunResult, folder: str | Path) -> tuple[Path, Path]:
    """report.md, report.json, resources.md/.json and squares.png (and .pdf) into ``folder``."""
    from spinnaker.description import BEE_DIFFERENCES
    from spinnaker.resources import resources, resources_markdown

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cfg = result.config
    rows = row_costs(result)
    an = analyse(rows, cfg)
    _squares(rows, an, next(iter(result.parts.values())).experiment.shapes["square"].reference, folder)
    desc, rasters, inputs = resource_trial(result)
    res = resources(desc, rasters, inputs)
    (folder / "resources.json").write_text(json.dumps(res, indent=1) + "\n")
    (folder / "resources.md").write_text("# Resources of the square controller (5 liquids)\n\n" + resources_markdown(res))
    n = len(next(iter(rows.values()))["dtw"])
    summary = ["| row | mean DTW (m) | 95 % interval | median | lost packets (in, out) |", "|---|---|---|---|---|"]
    for r, v in rows.items():
        s = an["summary"][r]
        lost = "" if v["lost"] is None else f"{int(v['lost'][0])}, {int(v['lost'][1])}"
        summary.append(f"| {ROWS[r]['label']} | {s['mean']:.2f} | [{s['ci_low']:.2f}, {s['ci_high']:.2f}] | "
                       f"{s['median']:.2f} | {lost} |")
    div = ["| pair | what differs | diverged | rate (95 % Wilson) | first divergence step (median of diverged) | "
           "mean-DTW ratio, all pairs | mean-DTW ratio, pairs that did not diverge |", "|---|---|---|---|---|---|---|"]
    for (a, b), p in an["pairs"].items():
        d = p["divergence"]
        fs = d["first_step"][d["first_step"] >= 0]
        ru = p["row"].extra.get("ratio_mean_undiverged")
        div.append(f"| ({b}) vs ({a}) | {p['what']} | {d['k']} of {d['n']} | {100 * d['rate']:.0f} % "
                   f"[{100 * d['interval'][0]:.0f}, {100 * d['interval'][1]:.0f}] | "
                   f"{int(np.median(fs)) if fs.size else ''} | {p['mean_ratio']:.3f} | "
                   f"{'' if ru is None else f'{ru:.3f}'} |")
    m = result.extras["membrane"]
    membrane = (f"One teacher-forced 1000-step trial of liquid 0 with identical inputs, noise and constants: largest "
                f"|dv| before the first spike difference (tick {m['first_spike_difference_tick']}) "
                f"{m['max_abs_mV_before_first_difference']:.4f} mV; over the whole trial {m['max_abs_mV']:.2f} mV; "
                f"spike agreement {100 * m['spike_agreement']:.2f} %; rates (b) {m['rate_b_Hz']:.1f} Hz, "
                f"(c) {m['rate_c_Hz']:.1f} Hz.")
    counters = []
    for r, v in rows.items():
        if v["counters"] is not None:
            counters.append(f"- {ROWS[r]['label']}: saturations {int(np.asarray(v['counters']['saturations']).sum())}, "
                            f"wraps {int(np.asarray(v['counters']['wraps']).sum())}, "
                            f"spikes {int(np.asarray(v['counters']['spikes']).sum())}")
    method = (
        f"Paired design: trial k of every row starts from the same seed (the study's seed key), so the same "
        f"per-trial constants and the very same noise array (supplied to the float model and the emulator alike); "
        f"a pair differs only in what the pair's row says. Statistic: per pair r = ln(DTW_new / DTW_ref); "
        f"equivalence at +-{100 * GOAL:.0f} % is decided by two one-sided Wilcoxon signed-rank tests of the location "
        f"of r against ln(0.9) and ln(1.1) (TOST, alpha 0.05); the location reported is the Hodges-Lehmann ratio "
        f"exp(median of Walsh averages of r) with its bootstrap 90 % interval. Ranks and the Hodges-Lehmann location "
        f"are robust to the few pairs that diverge: the closed loop amplifies differences of 1e-5 mV until the two "
        f"pens draw different paths. Divergence (reported separately): a pair diverges when its two pen-tip paths "
        f"(XY, forward kinematics) are ever more than {cfg.divergence_mm:g} mm apart at the same step.")
    header = {"design": f"{n} paired closed-loop trials of 2000 steps per row (root seed {cfg.seed}); raw DTW (m)",
              "quick": "yes: reduced counts, not the study's numbers" if cfg.quick else "no",
              "equivalence margin": f"+-{100 * GOAL:.0f} % (the project's goal, not the thesis's)",
              "seconds": round(result.seconds, 1)}
    sections = [("Method", method), ("Rows", "\n".join(summary)), ("Divergence", "\n".join(div)),
                ("Membrane error of (c) against (b)", membrane),
                ("Emulator counters (summed over trials, liquids and cores)", "\n".join(counters)),
                ("Resources of the square controller", resources_markdown(res)),
                ("Bee -> SpiNNaker differences", "\n".join(f"- {x}" for x in BEE_DIFFERENCES))]
    report_rows: list[Row] = [p["row"] for p in an["pairs"].values()]
    if "robustness" in result.extras:
        from . import robustness

        rrows, rtable = robustness.rows(result.extras["robustness"], cfg.seed)
        report_rows += rrows
        sections.insert(3, ("Chapters 6 and 7 on the emulator", robustness.__doc__.split("\n\n", 1)[1].strip()
                            + "\n\n" + rtable))
    md, js = write_report(folder, "SpiNNaker portability study: the chapter-5 square, five liquids, parallel mode",
                          header, report_rows, sections)
    data = json.loads(js.read_text())
    data["dtw"] = {r: v["dtw"].tolist() for r, v in rows.items()}
    data["summary"] = an["summary"]
    data["membrane_error_c_vs_b"] = json.loads(json.dumps(m, default=lambda o: np.asarray(o).tolist()))
    data["training_r2"] = {r: v["r2"] for r, v in rows.items()}
    data["quick"] = bool(cfg.quick)
    js.write_text(json.dumps(data, indent=1) + "\n")
    return md, js


def outputs(result: RunResult, folder: Path, figures: bool = True) -> Outputs:
    """The study's report and figure; the lines the command prints."""
    md, js = write_study_report(result, folder)
    data = json.loads(js.read_text())
    res = Outputs(files=[md, js])
    for r, s in data["summary"].items():
        res.lines.append(f"{ROWS[r]['label']:58s} DTW {s['mean']:7.2f} m [{s['ci_low']:.2f}, {s['ci_high']:.2f}]")
    for row in data["rows"]:
        res.lines.append(f"{row['quantity']}: {row['verdict']}")
    res.lines.append(f"report {md}; {result.seconds:.0f} s")
    return res
