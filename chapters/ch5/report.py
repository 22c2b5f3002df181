"""Chapter 5 report: every number and claim of the thesis beside ours, with verdicts that can fail
(the reporting standard of :mod:`chapters.reporting`; figures/ch5/report.{md,json})."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chapters import reporting as R

from lsmarm.bench import machine_line

from .config import (AUTHOR_READOUTS_REIMPLEMENTATION, COVERAGE_MM, GOOD_DTW_M, STUCK_DTW_M, THESIS_RESULTS)
from .experiment import MODES



def good(shape: str) -> tuple[float, str]:
    """(threshold, definition) of a good trial of ``shape`` (:data:`GOOD_DTW_M`)."""
    return GOOD_DTW_M[shape], f"good: raw DTW under {GOOD_DTW_M[shape]:g} m"


def _norm_mean(par: np.ndarray, ser: np.ndarray, mode: str) -> float:
    top = max(par.max(), ser.max())
    return float((par if mode == "parallel" else ser).mean() / top)


def shape_rows(result, shape: str, a: dict) -> list[R.Row]:
    """One shape's rows: costs, Z, and parallel against serial."""
    cfg = result.config
    n, N = a["n"], a["N"]
    large = N >= 2 * n
    T = THESIS_RESULTS
    rows: list[R.Row] = []
    for m in MODES:
        raw = a["raw_all"][m]
        r = R.Row(f"{shape} {m}: normalised DTW mean", T["dtw_norm"][shape][m], float(a["norm"][m].mean()), "",
                  median=float(np.median(a["norm"][m])), n=n,
                  note="each trial's raw DTW over the largest of the shape's 2 x n trials")
        if large:
            r.N = N
            R.judge(r, R.predictive_pair(a["raw_all"]["parallel"], a["raw_all"]["serial"], n,
                                         lambda p, s, m=m: _norm_mean(p, s, m), seed=cfg.seed))
        else:
            r.verdict = "n/a (no large run)"
        rows.append(r)
        r = R.statistic_row(f"{shape} {m}: raw DTW mean", T["dtw_raw"][shape][m], raw[:n], raw if large else None,
                            unit="m", success=good(shape), seed=cfg.seed,
                            note="thesis: the mean of the author's stored V-REP costs")
        if cfg.readouts == "author":
            r.extra["reimplementation"] = AUTHOR_READOUTS_REIMPLEMENTATION[shape][m]
        rows.append(r)
        rows.append(R.statistic_row(f"{shape} {m}: path DTW mean", None, a["draw_all"][m][:n],
                                    a["draw_all"][m] if large else None, unit="m", seed=cfg.seed,
                                    note="against the pen's path without its samples at rest (steps under 1 mm): "
                                         "the raw cost without the hold"))
    for m in MODES:
        rows.append(R.statistic_row(f"{shape} {m}: Z max-delta", T["z_max_delta_mm"][shape][m],
                                    a["z_max_delta_mm_all"][m][:n], a["z_max_delta_mm_all"][m] if large else None,
                                    stat=np.max, unit="mm", seed=cfg.seed, note="the largest |z - Z original| over n trials"))
    fig = T["z_figure"]
    z0 = 1000.0 * a["z0"]
    dz = z0 - T["z_original_mm"][shape]
    rows.append(R.Row(f"{shape}: Z original (Figures {fig[(shape, 'parallel')]}, {fig[(shape, 'serial')]})",
                      T["z_original_mm"][shape], round(z0, 3),
                      "equal to 0.01 mm" if abs(dz) < 0.01 else f"differs by {dz:+.3f} mm", unit="mm",
                      note="our pen tip's height at the start pose by forward kinematics of the URDF; the thesis's "
                           "comes from V-REP's model"))
    for m in MODES:
        for key, stat, word in (("z_max_mm", np.max, "maximum"), ("z_min_mm", np.min, "minimum")):
            v = a[f"{key}_all"][m]
            rows.append(R.statistic_row(f"{shape} {m}: Z {word} (Figure {fig[(shape, m)]})", T[key][shape][m], v[:n],
                                        v if large else None, stat=stat, unit="mm", seed=cfg.seed,
                                        note=f"the {word} height over n trials"))
    raw = a["raw_all"]
    rows.append(R.comparison_row(f"{shape}: parallel cheaper than serial (raw DTW, {N} trials each)", raw["parallel"],
                                 raw["serial"], "a < b", "parallel better (Figures 5.19-5.21)", unit="m",
                                 seed=cfg.seed))
    return rows


def claim_rows(result, analysis: dict) -> list[R.Row]:
    """The chapter's qualitative claims (thesis section 5.3), each decided by a computed test."""
    cfg = result.config
    rows: list[R.Row] = []
    sh = analysis
    if "square" in sh:
        a = sh["square"]
        cov = a["coverage_all"]
        med = float(np.median(cov["serial"]))
        rows.append(R.claim_row(
            "square serial: reaches no more than about half of the shape", "could not reach much more than one half "
            "of the total trajectory (5.3.1)", round(med, 3), bool(med <= 0.6),
            f"the median coverage of the serial squares (the fraction of the square's points the pen passes within "
            f"{COVERAGE_MM:g} mm of) is at most 0.6", parallel_median_coverage=float(np.median(cov["parallel"]))))
    if "triangle" in sh:
        a = sh["triangle"]
        n = a["n"]
        for m, thesis, text in (("serial", 1, "resembles the triangle in only one of ten trials (5.3.1)"),
                                ("parallel", n, "for all trials the triangle shape almost matches (5.3.1)")):
            ok = a["raw_all"][m] < GOOD_DTW_M["triangle"]
            r = R.count_row(f"triangle {m}: good trials among {n}", min(thesis, n), ok[:n],
                            ok if a["N"] >= 2 * n else None, good("triangle")[1], note=text, seed=cfg.seed)
            r.ours = int(ok[:n].sum())
            rows.append(r)
    if set(sh) == {"square", "triangle", "circle"}:
        per10 = {s: 10 * float(np.mean(sh[s]["raw_all"]["serial"] < GOOD_DTW_M[s])) for s in sh}
        holds = per10["circle"] > 1 and all(per10[s] <= 1 for s in ("square", "triangle"))
        rows.append(R.claim_row("circle: the only shape whose serial ensemble follows it in more than one trial",
                                "the only shape where serial followed the trajectory for more than one trial (5.3.1)",
                                {s: round(v, 2) for s, v in per10.items()}, holds,
                                "good serial trials per 10 (large-run rate x 10; good: raw DTW under the shape's "
                                f"threshold, {GOOD_DTW_M} m): more than 1 for the "
                                "circle, at most 1 for the square and the triangle"))
    fractions = {}
    for s, a in sh.items():
        p, q = a["raw_all"]["parallel"], a["raw_all"]["serial"]
        free = p < STUCK_DTW_M
        fractions[s] = float(np.mean(p[free] < q[free])) if free.any() else float("nan")
    if fractions:
        rows.append(R.claim_row(
            "parallel cheaper than serial in every trial, stuck trials aside",
            "besides the particular situations where the parallel system got stuck, its cost was always smaller "
            "than the serial one (5.3.2)", {s: round(v, 3) for s, v in fractions.items()},
            bool(all(v >= 0.95 for v in fractions.values())),
            f"trial k of parallel against trial k of serial over the large run, pairs whose parallel trial is stuck "
            f"(raw DTW >= {STUCK_DTW_M:g} m) left out: parallel cheaper in at least 95 % of the pairs of every shape"))
        ratios = {s: float(a["z_max_delta_mm"]["serial"].max() / a["z_max_delta_mm"]["parallel"].max())
                  for s, a in sh.items()}
        mean_ratio = float(np.mean(list(ratios.values())))
        thesis_ratios = []
        for s in sh:
            t = THESIS_RESULTS["z_max_delta_mm"][s]
            tp = t["parallel"]["text (section 5.3.4)"] if isinstance(t["parallel"], dict) else t["parallel"]
            thesis_ratios.append(t["serial"] / tp)
        rows.append(R.claim_row(
            "Z control: serial's Z max-delta more than six times parallel's, on average",
            f"on average more than six times better controlling the Z axis (5.3.4; its numbers give "
            f"{np.mean(thesis_ratios):.2f})", round(mean_ratio, 2), mean_ratio > 6,
            "the mean over shapes of serial / parallel Z max-delta (n trials each) exceeds 6",
            per_shape={s: round(v, 2) for s, v in ratios.items()}))
    return rows


def rows(result, analysis: dict) -> list[R.Row]:
    """Every row of the report: per shape, then the chapter's claims."""
    out: list[R.Row] = []
    for shape, a in analysis.items():
        out += shape_rows(result, shape, a)
    return out + claim_rows(result, analysis)


def training_section(result) -> str:
    """Markdown lines with each liquid's training fit (R^2 and RMSE per joint, normalised units)."""
    fitted = [(c, r.fit) for c, r in result.readouts.items() if r.fit]
    if not fitted:
        return "The author's stored readouts were used; nothing was trained."
    lines = ["| shape | liquid | rows | R^2 S0 / S1 / E1 / W1 | RMSE S0 / S1 / E1 / W1 |", "|---|---|---|---|---|"]
    for c, f in fitted:
        r2 = " / ".join(f"{v:.4f}" for v in np.ravel(f["r2"]))
        rm = " / ".join(f"{v:.4f}" for v in np.ravel(f["rmse"]))
        lines.append(f"| {c.shape} | {c.liquid} | {int(f['n_rows'])} | {r2} | {rm} |")
    return "\n".join(lines)


def hold_section(result, analysis: dict) -> str:
    """What the raw DTW is made of: the drawing phase against the hold after it, and where the parallel
    squares stop."""
    lines = ["The raw DTW compares the shape's points with the pen's every sample, the hold after the drawing "
             "ends included (the tests run twice the drawing's length, and each of the ~1000 samples at rest adds "
             "its distance to the shape's last point). Share of the raw cost that samples at rest add, "
             "1 - path / raw (path: the pen's samples at least 1 mm apart), over the large run:", ""]
    for s, a in analysis.items():
        parts = []
        for m in MODES:
            raw, draw = a["raw_all"][m], a["draw_all"][m]
            parts.append(f"{m} {100 * (1 - draw.mean() / raw.mean()):.0f} %")
        lines.append(f"- {s}: " + ", ".join(parts))
    if "square" in analysis:
        a = analysis["square"]
        setup = result.experiment.shapes["square"]
        tips = a["tips_all"]["parallel"]
        ok = a["raw_all"]["parallel"] < GOOD_DTW_M["square"]
        end = setup.reference[-1]
        gaps = 1000 * np.linalg.norm(tips[ok][:, -1, :2] + a["offset"] - end, axis=1)
        if gaps.size:
            lines += ["", f"Where the good parallel squares stop: the pen's last point is {np.median(gaps):.1f} mm "
                      f"(median; quartiles {np.percentile(gaps, 25):.1f}-{np.percentile(gaps, 75):.1f}) from the "
                      f"square's closing point; {int(np.sum(gaps > 15))} of {gaps.size} stop more than 15 mm short."]
    return "\n".join(lines)


def write(result, analysis: dict, folder: str | Path, extra_sections=(), report_rows=None) -> tuple[Path, Path]:
    """Write report.md and report.json for one run (``report_rows``: the rows, if already computed)."""
    cfg = result.config
    store = result.store
    a0 = next(iter(analysis.values()))
    header = {
        "backend": cfg.backend, "liquids": cfg.liquids, "readouts": cfg.readouts,
        "teacher": "(none: the author's stored readouts)" if cfg.readouts == "author" else
                   ("author's V-REP joints" if cfg.teacher == "vrep" else f"our IK (pen orientation '{cfg.ik}')"),
        "shapes": list(cfg.shapes), "training trials per liquid": 0 if cfg.readouts == "author" else cfg.train_trials,
        "test trials per mode (thesis-sized sample n)": cfg.test_trials,
        "large run per shape and mode (N)": a0["N"], "steps": cfg.steps, "noise sigma (nA)": cfg.noise_sigma,
        "root seed": cfg.seed,
        "wall time of the run (training and tests; a resumed run counts only what it computed), s":
            round(result.seconds, 1),
        "machine": machine_line(),
        "results": str(store.folder), "git revision": store.manifest.get("git_revision"),
        "liquid seeds": {s: [sp.meta.get("seeds") for sp in st.specs] for s, st in result.experiment.shapes.items()},
    }
    sections = [("Training fit", training_section(result)),
                ("The raw DTW and the hold after the drawing", hold_section(result, analysis)),
                ("How the numbers were computed",
                 "Tip by forward kinematics of the commanded joints. DTW (thesis sections 2.3.7 and 5.2.7; the "
                 "author's IJCNN2016_figures_generator.ipynb): all trials of a shape translated by one offset so "
                 "parallel trial 0 starts at the shape's first point; the cost of the shape's XY points against the "
                 "pen's XY; normalised by the largest of the shape's 2 n trials. Z max-delta: the largest "
                 "|z - Z original| over the n trials of a mode (mm). The large run's first n trials are the "
                 "thesis-sized sample (a trial's seed does not depend on how many trials run).")]
    sections += list(extra_sections)
    extra = ("independent re-implementation", "reimplementation") if cfg.readouts == "author" else None
    return R.write_report(folder, "Chapter 5: parallel vs serial ensembles of liquids", header,
                          report_rows if report_rows is not None else rows(result, analysis), sections,
                          extra_column=extra)
