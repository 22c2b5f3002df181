"""Chapter 6 report: every number and claim of the thesis beside ours, with verdicts that can fail
(the reporting standard of :mod:`chapters.reporting`; figures/ch6/report.{md,json})."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from chapters import reporting as R

from lsmarm.bench import machine_line as machine

from .config import (AUTHOR_READOUTS_REIMPLEMENTATION, FLAT_BAND, GRACEFUL_SHARE, LINEAR_R2, RECTANGLE,
                     RECTANGLES_AT_MAX, SLOPE_RATIO, STUCK_DTW_M, THESIS_RESULTS, Z_SHARE)
from .experiment import curve

T = THESIS_RESULTS
STUCK = (STUCK_DTW_M, f"not stuck: raw DTW under {STUCK_DTW_M:g} m")
NAMES = {"modular": "Modular", "monolithic": "Monolithic"}


def _key(level: float) -> float:
    return round(float(level), 6)


def _thesis_level(level: float) -> float | None:
    """The thesis's level equal to ``level`` (to 1e-6), or None."""
    for a in T["figure_6_8"]["modular"]:
        if abs(a - level) < 1e-6:
            return a
    return None


def _get(analysis: dict, system: str, level: float):
    for (s, a), lv in analysis["by"].items():
        if s == system and abs(a - level) < 1e-6:
            return lv
    return None


def _means(analysis: dict, system: str) -> dict:
    lv, m, _, _ = curve(analysis, system)
    return {_key(a): float(x) for a, x in zip(lv, m)}


def _thesis_means(system: str) -> dict:
    return {_key(a): float(v) for a, v in T["figure_6_8"][system].items()}


# --------------------------------------------------------------------------------------------------
# the tests behind the claims: each takes {level: mean} and returns (value, holds or None)


def flat_test(m: dict, upto: float = T["modular_flat_until"]):
    """Every mean of the levels above the first, up to ``upto``, within FLAT_BAND of the first level's."""
    lv = sorted(m)
    inside = [a for a in lv[1:] if a <= upto + 1e-9]
    if not inside:
        return None, None
    ratios = {a: round(m[a] / m[lv[0]], 3) for a in inside}
    return ratios, bool(all(abs(r - 1.0) <= FLAT_BAND for r in ratios.values()))


def fit_line(m: dict, start: float = T["modular_flat_until"]):
    """(slope per unit A_noise, R^2) of the least-squares line through the means of levels >= ``start``."""
    lv = np.array([a for a in sorted(m) if a >= start - 1e-9])
    if lv.size < 3:
        return None, None
    y = np.array([m[a] for a in lv])
    b = np.polyfit(lv, y, 1)
    res = y - np.polyval(b, lv)
    return float(b[0]), float(1.0 - res.var() / y.var()) if y.var() > 0 else float("nan")


def slope_test(mod: dict, mono: dict):
    """Modular rises about linearly from 1.4 (R^2 >= LINEAR_R2) with a slope like Monolithic's there."""
    sm, r2 = fit_line(mod)
    so, _ = fit_line(mono)
    if sm is None or so is None or so == 0:
        return None, None
    ratio = sm / so
    value = {"Modular slope (m per unit A_noise)": round(sm, 1), "Monolithic slope": round(so, 1),
             "ratio": round(ratio, 2), "Modular R^2": round(r2, 3)}
    return value, bool(sm > 0 and SLOPE_RATIO[0] <= ratio <= SLOPE_RATIO[1] and r2 >= LINEAR_R2)


def line_test(m: dict, upto: float = T["modular_flat_until"]):
    """Every mean above the first level, up to ``upto``, below the +10 %-per-0.1 line from the first level's
    mean: m(a) < m(a0) (1 + (a - a0))."""
    lv = sorted(m)
    a0 = lv[0]
    inside = [a for a in lv[1:] if a <= upto + 1e-9]
    if not inside:
        return None, None
    ratios = {a: round(m[a] / (m[a0] * (1.0 + (a - a0))), 3) for a in inside}
    return ratios, bool(all(r < 1.0 for r in ratios.values()))


def rising_test(m: dict):
    """The mean rises from every level to the next."""
    lv = sorted(m)
    if len(lv) < 2:
        return None, None
    d = {f"{a:g}->{b:g}": round(m[b] - m[a], 1) for a, b in zip(lv, lv[1:])}
    return d, bool(all(v > 0 for v in d.values()))


def graceful_test(m: dict):
    """The whole rise (last level - first) is positive and no neighbouring step carries more than
    GRACEFUL_SHARE of it."""
    lv = sorted(m)
    if len(lv) < 4:  # with fewer than three steps one of them carries a third of any rise
        return None, None
    y = np.array([m[a] for a in lv])
    rise = y[-1] - y[0]
    if rise <= 0:
        return {"rise (m)": round(float(rise), 1)}, False
    d = np.diff(y)
    k = int(np.argmax(d))
    share = float(d[k] / rise)
    return ({"largest step": f"{lv[k]:g}->{lv[k + 1]:g}", "its rise (m)": round(float(d[k]), 1),
             "share of the whole rise": round(share, 3)}, bool(share <= GRACEFUL_SHARE))


def trend_extras(analysis: dict, system: str) -> dict:
    """What a strict "rises at every level" leaves out: the falls between neighbouring levels that are
    significant (one-sided Welch p < ALPHA on the levels' n trials) and Spearman's rank correlation of
    A_noise with every trial's cost."""
    from scipy import stats

    lv = analysis["levels"]
    samples = [_get(analysis, system, a).sample for a in lv]
    falls = []
    for a, b, x, y in zip(lv, lv[1:], samples, samples[1:]):
        if y.mean() < x.mean():
            p = float(stats.ttest_ind(y, x, equal_var=False, alternative="less").pvalue)
            falls.append({"step": f"{a:g}->{b:g}", "p_one_sided": round(p, 4), "significant": p < R.ALPHA})
    rho = stats.spearmanr(np.repeat(lv, [x.size for x in samples]), np.concatenate(samples))
    return {"falls": falls, "significant_falls": int(sum(f["significant"] for f in falls)),
            "spearman_rho": round(float(rho.statistic), 3), "spearman_p": float(rho.pvalue)}


# --------------------------------------------------------------------------------------------------
# rows


def first_level_rows(result, analysis: dict) -> list[R.Row]:
    """The lowest level (the thesis's A_noise 1.0): means, stuck trials, the Monolithic's advantage."""
    cfg = result.config
    a0 = analysis["levels"][0]
    at_one = abs(a0 - 1.0) < 1e-9
    rows: list[R.Row] = []
    for s in analysis["systems"]:
        lv = _get(analysis, s, a0)
        large = "large run" if lv.N >= 2 * lv.n else "bootstrap of the n trials"
        r = R.statistic_row(f"{NAMES[s]}: raw DTW mean at A_noise {a0:g}", T["dtw_mean_1"][s] if at_one else None,
                            lv.sample, lv.dtw, unit="m", success=STUCK, seed=cfg.seed,
                            note=f"thesis: the author's figures notebook, cell 15; interval: {large}")
        if cfg.readouts == "author":
            ri = AUTHOR_READOUTS_REIMPLEMENTATION[s]
            r.extra["reimplementation"] = (f"{ri['mean']:g}" + (f" (median {ri['median']:g}, {ri['note']})"
                                                                if "median" in ri else ""))
        rows.append(r)
        ok = ~lv.stuck
        if ok[: lv.n].sum() >= 2:
            rows.append(R.statistic_row(f"{NAMES[s]}: raw DTW mean of the trials that are not stuck, A_noise {a0:g}",
                                        None, lv.sample[ok[: lv.n]], lv.dtw[ok], unit="m", seed=cfg.seed,
                                        note=f"stuck: raw DTW >= {STUCK_DTW_M:g} m"))
        c = R.count_row(f"{NAMES[s]}: stuck trials among {lv.n} at A_noise {a0:g}", T["stuck_1"][s] if at_one else None,
                        lv.stuck[: lv.n], lv.stuck, f"stuck: raw DTW >= {STUCK_DTW_M:g} m",
                        note="thesis: counted off Figure 6.5a", seed=cfg.seed)
        c.ours = int(lv.stuck[: lv.n].sum())
        rows.append(c)
    if set(analysis["systems"]) == {"modular", "monolithic"}:
        mod, mono = _get(analysis, "modular", a0), _get(analysis, "monolithic", a0)
        n = mod.n

        def pct(a, b):
            return float(100.0 * (1.0 - b.mean() / a.mean()))

        r = R.Row(f"Monolithic's mean lower than Modular's at A_noise {a0:g}, 100 (1 - Monolithic / Modular)",
                  T["monolithic_lower_pct"] if at_one else None, pct(mod.sample, mono.sample), "", unit="%", n=n,
                  note="thesis: 38.76 in the figures notebook, cell 15; section 6.3: \"about 39 %\"")
        r.N = min(mod.N, mono.N)
        r.extra["median_based"] = float(100.0 * (1.0 - np.median(mono.sample) / np.median(mod.sample)))
        R.judge(r, R.predictive_pair(mod.dtw, mono.dtw, n, pct, seed=cfg.seed))
        rows.append(r)
    return rows


def level_rows(result, analysis: dict) -> list[R.Row]:
    """Every other level's mean against Figure 6.8's reading (bootstrap of the level's n trials)."""
    cfg = result.config
    rows = []
    for s in analysis["systems"]:
        for a in analysis["levels"][1:]:
            lv = _get(analysis, s, a)
            ta = _thesis_level(a)
            r = R.statistic_row(f"{NAMES[s]}: raw DTW mean at A_noise {a:g}",
                                None if ta is None else T["figure_6_8"][s][ta], lv.sample, lv.dtw, unit="m",
                                success=STUCK, seed=cfg.seed,
                                note="thesis: read off Figure 6.8 (about +-1 m); interval: bootstrap of the n trials")
            r.extra["sem"] = lv.summary()["sem"]
            rows.append(r)
    return rows


def comparison_rows(result, analysis: dict) -> list[R.Row]:
    """Monolithic against Modular at every level the thesis ran: Welch, Mann-Whitney and the effect,
    judged against the direction of Figure 6.8's means."""
    if set(analysis["systems"]) != {"modular", "monolithic"}:
        return []
    rows = []
    for a in analysis["levels"]:
        ta = _thesis_level(a)
        if ta is None:
            continue
        mono, mod = _get(analysis, "monolithic", a), _get(analysis, "modular", a)
        tm, tn = T["figure_6_8"]["monolithic"][ta], T["figure_6_8"]["modular"][ta]
        direction = "a < b" if tm < tn else "a > b"
        word = "lower" if tm < tn else "higher"
        rows.append(R.comparison_row(
            f"A_noise {a:g}: Monolithic against Modular (raw DTW, {mono.n} trials each)", mono.sample, mod.sample,
            direction, f"Monolithic {word} (Figure 6.8: {tm:g} vs {tn:g} m)", unit="m", seed=result.config.seed))
    return rows


def claim_rows(result, analysis: dict) -> list[R.Row]:
    """The chapter's qualitative claims (thesis sections 6.2.2-6.4), each decided by a computed test; the
    same test on Figure 6.8's readings is shown beside ours (``thesis_readings``)."""
    rows: list[R.Row] = []
    systems = analysis["systems"]
    both = set(systems) == {"modular", "monolithic"}
    levels = analysis["levels"]
    ms = {s: _means(analysis, s) for s in systems}
    tm = {s: _thesis_means(s) for s in ("modular", "monolithic")}

    def on_thesis(test, *args):
        v, h = test(*args)
        return {"value": v, "holds": h}

    if "modular" in systems:
        v, h = flat_test(ms["modular"])
        rows.append(R.claim_row("Modular roughly flat from 1.0 to 1.4", "an almost constant behaviour up to "
                                "Anoise=1.4 (6.3)", v, h, f"every level's mean from 1.1 to 1.4 within {FLAT_BAND:.0%} "
                                "of the mean at the first level (value: mean / first level's mean)",
                                thesis_readings=on_thesis(flat_test, tm["modular"])))
        v, h = line_test(ms["modular"])
        rows.append(R.claim_row("Modular below its +10 %-per-step line up to 1.4", "able to withstand the noise "
                                "better than a simple linear growth as showed by the dashed blue line (6.3, "
                                "Figure 6.8)", v, h, "mean(A) < mean(first level) x (1 + (A - first level)) at "
                                "every level from 1.1 to 1.4 (value: mean / line)",
                                thesis_readings=on_thesis(line_test, tm["modular"])))
    if both:
        v, h = slope_test(ms["modular"], ms["monolithic"])
        rows.append(R.claim_row("Modular rising about linearly from 1.4 with a slope like Monolithic's",
                                "started growing linearly with nearly the same slope as the Monolithic approach "
                                "(6.3)", v, h, f"least-squares lines through the level means from 1.4 on: Modular's "
                                f"slope positive with R^2 >= {LINEAR_R2:g}, and Modular / Monolithic slope in "
                                f"[{SLOPE_RATIO[0]:.2f}, {SLOPE_RATIO[1]:.2f}]",
                                thesis_readings=on_thesis(slope_test, tm["modular"], tm["monolithic"])))
    if "monolithic" in systems:
        v, h = rising_test(ms["monolithic"])
        rows.append(R.claim_row("Monolithic rising at every level", "the Monolithic configuration always increased "
                                "its DTW path cost with the increase of noise (6.3)", v, h,
                                "the mean rises from every level to the next (value: the rises, m)",
                                thesis_readings=on_thesis(rising_test, tm["monolithic"]),
                                **trend_extras(analysis, "monolithic")))
    for s in systems:
        v, h = graceful_test(ms[s])
        rows.append(R.claim_row(f"{NAMES[s]} degrades gracefully", "did not catastrophically fail, but the DTW path "
                                "cost grew in a well behaved manner ... without abrupt changes (6.3)", v, h,
                                f"the mean's whole rise from the first to the last level is positive and no step of "
                                f"one level raises it by more than {GRACEFUL_SHARE:.2f} of that rise",
                                thesis_readings=on_thesis(graceful_test, tm[s])))
    top = levels[-1]
    if "modular" in systems:
        counts = {NAMES[s]: int(_get(analysis, s, top).rectangle[: analysis["n"]].sum()) for s in systems}
        n = analysis["n"]
        rows.append(R.claim_row(f"Modular still drawing rectangles at A_noise {top:g}", "the Modular approach still "
                                "can produce some rectangular forms even with Anoise = 2.0 (6.3, Figure 6.5c)", counts,
                                counts["Modular"] >= RECTANGLES_AT_MAX,
                                f"at least {RECTANGLES_AT_MAX} of the {n} Modular trials draw a rectangle: the pen "
                                f"turns >= {RECTANGLE['turn_deg']:g} degrees around the centre of its path's bounding "
                                f"box, both box sides are >= {RECTANGLE['side_fraction']:.0%} of the square's and it "
                                f"passes within {RECTANGLE['tolerance']:.0%} of the box's shorter side of >= "
                                f"{RECTANGLE['coverage']:.0%} of 160 points along the box's sides (value: trials "
                                "that do)"))
    zs = {}
    for s in systems:
        lv = _get(analysis, s, top)
        z, reach = float(lv.z_max_delta_mm[: lv.n].max()), float(lv.xy_reach_mm[: lv.n].max())
        zs[NAMES[s]] = {"Z max-delta (mm)": round(z, 2), "XY reach (mm)": round(reach, 1),
                        "ratio": round(z / reach, 4)}
    rows.append(R.claim_row(f"Z barely affected at A_noise {top:g}", "the Z axis (or the height control) is barely "
                            "affected (6.3, Figures 6.6 and 6.7)", zs,
                            bool(all(v["ratio"] <= Z_SHARE for v in zs.values())),
                            f"for every system, the largest |z - z_start| over the level's n trials is at most "
                            f"{Z_SHARE:.0%} of the largest XY distance of the pen from its start over the same trials"))
    if both:
        a0 = levels[0]
        mod, mono = _get(analysis, "modular", a0), _get(analysis, "monolithic", a0)
        x, y = mono.sample[~mono.stuck[: mono.n]], mod.sample[~mod.stuck[: mod.n]]
        if x.size >= 2 and y.size >= 2:
            c = R.compare(x, y, seed=result.config.seed)
            holds = not (c.p_welch < R.ALPHA or c.p_rank < R.ALPHA)
            rows.append(R.claim_row(
                f"the difference at A_noise {a0:g} explained by stuck trials", "This type of system, sometimes, get "
                "stuck ... the difference between Modular and Monolithic approaches, with Anoise = 1.0, could be "
                "explained by the limited number of simulated steps (6.3)",
                {"Monolithic - Modular, trials not stuck (m)": round(c.diff, 2),
                 "Monolithic - Modular, all trials (m)": round(float(mono.sample.mean() - mod.sample.mean()), 2)},
                holds, f"among the n trials that are not stuck (raw DTW < {STUCK_DTW_M:g} m) Monolithic and Modular do "
                f"not differ: Welch and Mann-Whitney p >= {R.ALPHA:g} (here p = {c.p_welch:.2g} and {c.p_rank:.2g})",
                n_not_stuck={"Monolithic": int(x.size), "Modular": int(y.size)}))
    spec = result.experiment.setup.specs[0]
    dv = float(spec.params.v_thresh - spec.params.v_reset[0])
    snr = {f"{a:g}": round((dv / a) ** 2, 4) for a in (1.0, 2.0)}
    rows.append(R.claim_row("signal-to-noise ratio (Delta V / A_noise)^2 from A_noise 1.0 to 2.0",
                            "Delta V ~ 1.2 mV; SNR varied from 1.44 to 0.36 (6.2.2)", snr,
                            bool(abs(snr["1"] - T["snr"][1.0]) < 0.005 and abs(snr["2"] - T["snr"][2.0]) < 0.005),
                            f"Delta V = v_thresh - the lowest reset voltage of the liquids' parameters = {dv:.2f} mV; "
                            "the SNR at 1.0 and 2.0 equal the thesis's 1.44 and 0.36 to 0.005"))
    return rows


def rows(result, analysis: dict) -> list[R.Row]:
    """Every row of the report: the first level, the other levels, the comparisons, the claims."""
    return (first_level_rows(result, analysis) + level_rows(result, analysis) + comparison_rows(result, analysis)
            + claim_rows(result, analysis))


# --------------------------------------------------------------------------------------------------
# sections


def training_section(result) -> str:
    """Markdown lines with each readout's training fit (R^2 and RMSE per joint, normalised units)."""
    fitted = [(c, r.fit, r.coef.shape) for c, r in result.readouts.items() if r.fit]
    if not fitted:
        return "The author's stored ICONIP2016 readouts were used; nothing was trained."
    lines = ["| readout | inputs | rows | R^2 S0 / S1 / E1 / W1 | RMSE S0 / S1 / E1 / W1 |", "|---|---|---|---|---|"]
    for c, f, shape in fitted:
        r2 = " / ".join(f"{v:.5f}" for v in np.ravel(f["r2"]))
        rm = " / ".join(f"{v:.4f}" for v in np.ravel(f["rmse"]))
        lines.append(f"| {c.name} | {shape[1]} | {int(f['n_rows'])} | {r2} | {rm} |")
    return "\n".join(lines)


def level_section(analysis: dict) -> str:
    """Per level and system: mean +- standard error, median, stuck trials, rectangles, Z, Figure 6.8's reading."""
    lines = ["| A_noise | system | mean +- SE (m) | median (m) | Figure 6.8 (m) | stuck | rectangles | "
             "Z max-delta (mm) |", "|---|---|---|---|---|---|---|---|"]
    for a in analysis["levels"]:
        for s in analysis["systems"]:
            lv = _get(analysis, s, a)
            sm = lv.summary()
            ta = _thesis_level(a)
            th = "" if ta is None else f"{T['figure_6_8'][s][ta]:g}"
            lines.append(f"| {a:g} | {NAMES[s]} | {sm['mean']:.2f} +- {sm['sem']:.2f} | {sm['median']:.2f} | {th} | "
                         f"{int(lv.stuck[: lv.n].sum())} | {int(lv.rectangle[: lv.n].sum())} | "
                         f"{lv.z_max_delta_mm[: lv.n].max():.2f} |")
    return "\n".join(lines)


def all_levels_comparison(result, analysis: dict, report_rows=()) -> str:
    """Welch and Mann-Whitney at every level of the run (the thesis's and any other); the comparison rows'
    own tests are reused where a row exists."""
    if set(analysis["systems"]) != {"modular", "monolithic"}:
        return "Only one system ran."
    done = {r.quantity.split(":")[0]: R.Comparison(**r.extra["comparison"]) for r in report_rows
            if r.kind == "comparison" and "comparison" in r.extra}
    lines = ["| A_noise | Monolithic - Modular, mean (m) [bootstrap 95 %] | Welch t, p | Mann-Whitney p | "
             "medians Mon. / Mod. (m) |", "|---|---|---|---|---|"]
    for a in analysis["levels"]:
        mono, mod = _get(analysis, "monolithic", a), _get(analysis, "modular", a)
        c = done.get(f"A_noise {a:g}") or R.compare(mono.sample, mod.sample, seed=result.config.seed)
        lines.append(f"| {a:g} | {c.diff:+.2f} [{c.diff_low:+.2f}, {c.diff_high:+.2f}] | {c.t:.2f}, {c.p_welch:.2g} | "
                     f"{c.p_rank:.2g} | {np.median(mono.sample):.2f} / {np.median(mod.sample):.2f} |")
    return "\n".join(lines)


def author_section(folder: Path, cfg) -> str | None:
    """The author's readouts beside ours: the lowest level of the author-readout report in
    ``folder/author-readouts`` when one exists (written by ``--readouts author``)."""
    if cfg.readouts == "author":
        return None
    p = Path(folder) / "author-readouts" / "report.json"
    if not p.exists():
        return ("No author-readout run found beside this report (run `python -m chapters.ch6 --readouts author "
                "--level-max 1.0`; `make chapter6` does when the author data is there).")
    data = json.loads(p.read_text())
    lines = [f"From `{p}` (results: `{data['header'].get('results')}`), the author's ICONIP2016 readouts on our "
             "liquids:", "", "| quantity | thesis | author's readouts, ours (n) | median | independent "
             "re-implementation | verdict |", "|---|---|---|---|---|---|"]
    for r in data["rows"]:
        if r["quantity"].startswith(("Modular: raw DTW mean at", "Monolithic: raw DTW mean at")) and \
                r["quantity"].endswith(f"A_noise {cfg.level_min:g}"):
            lines.append(f"| {r['quantity']} | {R._fmt(r['thesis'])} | {R._fmt(r['ours'])} ({r['n']}) | "
                         f"{R._fmt(r['median'])} | {r['extra'].get('reimplementation', '')} | {r['verdict']} |")
    return "\n".join(lines)


def write(result, analysis: dict, folder: str | Path, extra_sections=(), report_rows=None) -> tuple[Path, Path]:
    """Write report.md and report.json for one run (``report_rows``: the rows, if already computed)."""
    from .experiment import replay_section, test_trials

    cfg = result.config
    store = result.store
    if report_rows is None:
        report_rows = rows(result, analysis)
    header = {
        "backend": cfg.backend, "readouts": cfg.readouts,
        "teacher": "(none: the author's stored readouts)" if cfg.readouts == "author" else
                   ("author's V-REP joints" if cfg.teacher == "vrep" else f"our IK (pen orientation '{cfg.ik}')"),
        "systems": list(cfg.systems), "noise levels A_noise": [f"{a:g}" for a in cfg.levels],
        "training trials per readout": 0 if cfg.readouts == "author" else cfg.train_trials,
        "training noise sigma (nA)": cfg.noise_sigma,
        "test trials per level and system (thesis-sized sample n)": cfg.test_trials,
        f"trials per system at A_noise {cfg.levels[0]:g} (N)": test_trials(cfg, cfg.levels[0]),
        "steps": cfg.steps, "root seed": cfg.seed,
        "wall time of the run (training and tests; a resumed run counts only what it computed), s":
            round(result.seconds, 1),
        "machine": machine(),
        "results": str(store.folder), "git revision": store.manifest.get("git_revision"),
        "liquid seeds": [sp.meta.get("seeds") for sp in result.experiment.setup.specs],
    }
    sections = [("Training fit", training_section(result)),
                ("Every level", level_section(analysis)),
                ("Monolithic against Modular at every level", all_levels_comparison(result, analysis, report_rows)),
                ("MuJoCo replay", replay_section(analysis)),
                ("How the numbers were computed",
                 "Tip by forward kinematics of the commanded joints. Raw DTW (thesis sections 2.3.7 and 6.2.3.1; "
                 "the author's ICONIP2016_figures_generator.ipynb cell 12): the square's 1000 XY points against the "
                 "pen's 2001, every trial of a level translated by one offset so that the level's trial 0 starts at "
                 "the square's first point (all trials start from the same joints, so every trial's start is trial "
                 "0's; checked). Means, standard errors (ddof 1) and medians over the n trials of a level. The "
                 "lowest level's large run: its first n trials are the thesis-sized sample (a trial's seed does "
                 "not depend on how many trials run); the other levels' intervals bootstrap their n trials.")]
    a = author_section(Path(folder), cfg)
    if a:
        sections.append(("The author's readouts beside ours", a))
    sections += list(extra_sections)
    extra = ("independent re-implementation", "reimplementation") if cfg.readouts == "author" else None
    return R.write_report(folder, "Chapter 6: Modular and Monolithic ensembles under noise", header, report_rows,
                          sections, extra_column=extra)
