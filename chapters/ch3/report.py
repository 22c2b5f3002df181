"""Chapter 3's report rows: the thesis's orderings and its two numbers (Figures 3.19, 3.20) as computed rows
with verdicts (the reporting standard, chapters/reporting.py). The thesis prints no NCE values: every
ranking is a claim or a comparison on our trials."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chapters.reporting import Row, claim_row, comparison_row, write_report

from .config import BOUNDS, LINES, THESIS_RESULTS
from .experiment import DT_MS, FIT_SET, fit_scores, generalisation, group1, group2, sem

CLAIMS = THESIS_RESULTS["claims"]


def _intact(a: dict, s: str) -> np.ndarray:
    return a["group1"][s]["cells"][(1.0, 0)]["all"]


def ranking_rows(a: dict) -> list[Row]:
    """Set B the best at 1x / intact, and the orderings of sections 3.3.1.1-3.3.1.4."""
    rows = []
    g1 = list(a["group1"])
    if len(g1) >= 2:
        means = {s: float(_intact(a, s).mean()) for s in g1}
        best = min(means, key=means.get)
        rows.append(claim_row("Group 1: the set with the smallest cumulative NCE (noise 1x, intact)", CLAIMS["best"],
                              best, best == "B", "argmin over the sets of the mean NCE of all lines' trials",
                              ranking=", ".join(f"{s} {means[s]:.4f}" for s in sorted(means, key=means.get))))
    pairs = [("B", "A", "a < b", "facilitation"), ("B", "C", "a < b", "facilitation"),
             ("C", "D", "a = b", "stp"), ("H", "I", "a = b", "stp"),
             ("E", "B", "a > b", "delay"), ("E", "F", "a > b", "delay"), ("E", "G", "a > b", "delay"),
             ("F", "B", "a > b", "fg"), ("G", "B", "a > b", "fg")]
    for x, y, d, key in pairs:
        if x in a["group1"] and y in a["group1"]:
            r = comparison_row(f"cumulative NCE, Set {x} vs Set {y} (noise 1x, intact)", _intact(a, x), _intact(a, y),
                               d, CLAIMS[key])
            if key == "stp":
                r.note += ("; STP's D and F are in ms (Table 2.2 and the author's code): with D, F <= 1.2 ms and "
                           "inter-spike intervals >= 2 ms a synapse nearly recovers between spikes, so STP acts "
                           "almost as a static weight w U")
            rows.append(r)
            if key == "stp":  # the thesis's own criterion: the means within each other's standard error
                ea, eb = _intact(a, x), _intact(a, y)
                gap = abs(ea.mean() - eb.mean())
                rows.append(claim_row(f"Set {x} vs {y}: means within the standard error bars", CLAIMS["stp"], gap,
                                      bool(gap <= sem(ea) + sem(eb)),
                                      "|mean difference| <= SE(a) + SE(b) (the error bars touch)"))
    return rows


def set_b_rows(a: dict) -> list[Row]:
    """Figure 3.19's 2 cm and Figure 3.20's 16 Hz."""
    if "B" not in a["group1"]:
        return []
    d = a["group1"]["B"]["intact"]
    k = int(BOUNDS["early_ms"] / DT_MS)
    worst = {n: float(d[n]["err"][:, :k].mean(axis=0).max()) for n in LINES}
    holds = all(v < THESIS_RESULTS["set_b_error_cm"] / 100 for v in worst.values())
    rows = [claim_row("Set B: the largest mean error distance over the first 250 ms, every line", CLAIMS["error_2cm"],
                      100 * max(worst.values()), holds,
                      "per line the 50 trials' mean error distance, its maximum over t < 250 ms, < 2 cm on all lines",
                      unit="cm", per_line_cm={n: 100 * v for n, v in worst.items()})]
    w = int(BOUNDS["rate_window_ms"] / DT_MS)
    rate = float(np.mean([d[n]["rate"][:, -w:].mean() for n in LINES]))
    lo, hi = BOUNDS["rate_hz"]
    rows.append(claim_row(f"Set B: the liquid's mean firing rate over the last {BOUNDS['rate_window_ms']:g} ms (per "
                          "neuron)", CLAIMS["rate"], rate, bool(lo <= rate <= hi),
                          f"the mean over all neurons, trials and lines, within [{lo:g}, {hi:g}] Hz "
                          f"(\"approximately {THESIS_RESULTS['set_b_rate_hz']:g}Hz\")", unit="Hz",
                          note="the per-neuron rate is not what the thesis's 16 Hz measures: see the next row, "
                               "and chapters/ch3/README.md for the author's own runs' spike counts"))
    rows.append(dip_row(a["group1"]["B"]))
    return rows


def dip_row(d: dict) -> Row:
    """Figure 3.20's "simulation frequency": the frequency of the population rate's dips (the vertical white lines
    of its averaged raster), from the last two dips of the movement."""
    dips = d["dips"]
    lo, hi = BOUNDS["rate_hz"]
    freq = 1000.0 / (DT_MS * np.diff(dips)) if dips.size >= 2 else np.array([])
    last = float(freq[-1]) if freq.size else float("nan")
    return claim_row("Set B: the frequency of the population rate's dips (Figure 3.20's vertical white lines) at the "
                     "end of the movement", CLAIMS["rate"], last, bool(lo <= last <= hi) if freq.size else None,
                     f"dips: steps whose rate (averaged over all trials and lines) is below "
                     f"{BOUNDS['dip_fraction']:g} of the median of the {BOUNDS['dip_half_window']} steps on either "
                     f"side; the frequency 1 / (interval between the last two dips), within [{lo:g}, {hi:g}] Hz",
                     unit="Hz", dip_steps=[int(k) for k in dips],
                     interval_frequencies_hz=[round(float(f), 2) for f in freq])


def degradation_rows(a: dict, config) -> list[Row]:
    """Graceful degradation: the cumulative NCE grows with decimation and noise, but not abruptly."""
    rows = []
    f = BOUNDS["graceful_factor"]
    for axis, levels, key in (("kill", [k for k in config.kill_levels if k], lambda v: (1.0, v)),
                              ("noise", [x for x in config.noise_levels if x != 1.0], lambda v: (v, 0))):
        if not levels or not a["group1"]:
            continue
        ratios = {s: {lv: float(d["cells"][key(lv)]["all"].mean() / d["cells"][(1.0, 0)]["all"].mean())
                      for lv in levels} for s, d in a["group1"].items()}
        worst = max(max(r.values()) for r in ratios.values())
        grows = sum(r[levels[-1]] > 1.0 for r in ratios.values())
        what = "killed neurons" if axis == "kill" else "x the training i_noise"
        rows.append(claim_row(f"graceful degradation with {what} ({', '.join(map(str, levels))})", CLAIMS["graceful"],
                              worst, bool(worst <= f and grows >= len(ratios) / 2),
                              f"the cumulative NCE at the largest level above the intact 1x one for at least half the "
                              f"sets ({grows} of {len(ratios)}), and no set's ratio to it above {f:g} (abrupt)",
                              ratios={s: {str(k): v for k, v in r.items()} for s, r in ratios.items()}))
    if a["readout"]:
        base = a["readout"][min(a["readout"])]["all"].mean()
        ratios = {r: float(v["all"].mean() / base) for r, v in a["readout"].items()}
        top = max(ratios)
        rows.append(claim_row("Set A: graceful degradation with zeroed readout weights", CLAIMS["readout_decimation"],
                              max(ratios.values()), bool(max(ratios.values()) <= f),
                              f"cumulative NCE relative to 0 zeroed weights at most {f:g} at every level "
                              f"({config.readout_trials} trials per line and level)",
                              ratios={str(k): v for k, v in ratios.items()}, largest_level=top))
    return rows


def generalisation_rows(a: dict) -> list[Row]:
    g = a["gen"]
    if len(g) < 2:
        return []
    rows = []
    means = {s: float(v["all"].mean()) for s, v in g.items()}
    if "G" in g:
        sig = []
        for s in g:
            if s == "G":
                continue
            r = comparison_row(f"generalisation cumulative NCE, Set G vs Set {s}", g["G"]["all"], g[s]["all"], "a > b",
                               CLAIMS["generalisation"])
            rows.append(r)
            sig.append(r.verdict.startswith("reproduced"))
        others = [s for s in g if s != "G"]
        from chapters.reporting import compare

        other_sig = [(x, y) for i, x in enumerate(others) for y in others[i + 1:]
                     if compare(g[x]["all"], g[y]["all"]).p_welch < 0.05 and compare(g[x]["all"], g[y]["all"]).p_rank < 0.05]
        rows.append(claim_row("generalisation: only Set G significantly worse", CLAIMS["generalisation"],
                              max(means, key=means.get), bool(all(sig) and not other_sig),
                              "G worse than every other set (Welch and Mann-Whitney p < 0.05) and no two other sets "
                              "significantly different", means=means,
                              other_significant_pairs=[f"{x}-{y}" for x, y in other_sig]))
    return rows


def group2_rows(a: dict) -> list[Row]:
    g = a["group2"]
    if len(g) < 2:
        return []
    means = {s: float(v["all"].mean()) for s, v in g.items()}
    line2 = {s: float(v["lines"][2].mean()) for s, v in g.items()}
    b, b2 = min(means, key=means.get), min(line2, key=line2.get)
    return [claim_row("Group 2: the set with the smallest cumulative NCE", CLAIMS["group2_best"], b, b == "K",
                      "argmin over J-M of the mean NCE of all lines' trials", means=means),
            claim_row("Group 2: the set with the smallest NCE on line 2", CLAIMS["group2_line2"], b2, b2 == "J",
                      "argmin over J-M of line 2's mean NCE", means=line2)]


def rows(result, a: dict) -> list[Row]:
    return (ranking_rows(a) + set_b_rows(a) + degradation_rows(a, result.config) + generalisation_rows(a)
            + group2_rows(a))


def nce_table(a: dict) -> str:
    """Every set's cumulative NCE per (noise, kill) cell: mean +- SE (n)."""
    lines = []
    for s, d in a["group1"].items():
        cells = " ".join(f"[{x:g}x, {k}] {v['all'].mean():.4f}+-{sem(v['all']):.4f}"
                         for (x, k), v in d["cells"].items())
        lines.append(f"- Set {s}: {cells}")
    for s, d in a["gen"].items():
        lines.append(f"- generalisation, Set {s}: {d['all'].mean():.4f}+-{sem(d['all']):.4f} (n {d['all'].size})")
    for s, d in a["group2"].items():
        per = ", ".join(f"line {n} {v.mean():.4f}" for n, v in d["lines"].items())
        lines.append(f"- Group 2, Set {s}: {d['all'].mean():.4f}+-{sem(d['all']):.4f} ({per})")
    for r, d in a["readout"].items():
        lines.append(f"- Set A, {r} readout weights zeroed: {d['all'].mean():.4f}+-{sem(d['all']):.4f}")
    return "\n".join(lines)


def fit_table(result, a: dict) -> str:
    """Every readout's fit on its own training rows, and Set C's on fresh open-loop trials of its training inputs
    (Figure 3.14): RMSE (N m) and R^2 per torque."""
    lines = []
    for c, ro in result.readouts.items():
        what = "without the OLS's noise" if c.tag("clean") is not None else "noisy OLS"
        lines.append(f"- Set {c.mode} ({what}), its {ro.fit['n_rows']} training rows: R^2 "
                     + ", ".join(f"{x:.3f}" for x in np.atleast_1d(ro.fit["r2"])) + "; RMSE "
                     + ", ".join(f"{x:.4f}" for x in np.atleast_1d(ro.fit["rmse"])) + " N m")
    cyc = result.experiment.reach_training(FIT_SET)
    for n, out in a["fit"].items():
        T = len(cyc.teachers[n].tau)
        sc = fit_scores(out[:, :T], cyc.targets(n)[:T])
        lines.append(f"- Set {FIT_SET}, line {n}, {out.shape[0]} open-loop trials on the training inputs (the "
                     f"{T} movement steps, against the next step's torque): R^2 {sc['r2'][0]:.3f}, {sc['r2'][1]:.3f}; "
                     f"RMSE {sc['rmse'][0]:.4f}, {sc['rmse'][1]:.4f} N m (torques 1, 2)")
    return "\n".join(lines)


def write(result, a: dict, folder: Path, report_rows: list[Row], machine: str = "") -> tuple[Path, Path]:
    cfg = result.config
    header = {
        "thesis": "R. de Azambuja, PhD thesis, chapter 3 (sections 3.2-3.3, Tables 3.1 and 3.2)",
        "configuration": ", ".join(f"{k}={v}" for k, v in cfg.to_dict().items()),
        "refractoriness": ("brian1.4: what Brian 1.4 ran (no hold, its float next-allowed test, one reset value "
                           "per step)" if cfg.refractory == "brian1.4" else
                           "hold: the thesis's text (one-step hold, a reset drawn per spike)"),
        "Set E": f"i_noise / i_offset x {cfg.e_scale:g} (Table 3.1 says Default; section 3.3.1.4 says Set B's)",
        "results": str(result.store.folder),
        "wall time": f"{result.seconds:.1f} s" + (f" ({machine})" if machine else ""),
    }
    sections = [("Cumulative NCE per set and condition (mean +- standard error)", nce_table(a)),
                ("The readouts' fit (Figure 3.14)", fit_table(result, a))]
    return write_report(folder, "Chapter 3: the torque-controlled 2-DOF arm", header, report_rows, sections)
