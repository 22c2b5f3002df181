"""Chapter 5 report: every number the thesis reports beside ours (figures/ch5/report.{md,json})."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chapters.reporting import Row, mean_row, stat_row, write_report

from .config import AUTHOR_READOUTS_REIMPLEMENTATION, THESIS_RESULTS
from .experiment import MODES


def rows(result, analysis: dict) -> list[Row]:
    """The report's rows: normalised and raw DTW means, Z max-delta and the t-test per shape."""
    cfg = result.config
    out: list[Row] = []
    for shape, a in analysis.items():
        for m in MODES:
            out.append(mean_row(f"{shape} {m}: normalised DTW mean", THESIS_RESULTS["dtw_norm"][shape][m],
                                a["norm"][m]))
        for m in MODES:
            out.append(mean_row(f"{shape} {m}: raw DTW mean", THESIS_RESULTS["dtw_raw"][shape][m], a["raw"][m],
                                unit="m", note="author's stored V-REP results"))
            if cfg.readouts == "author":
                out.append(mean_row(f"{shape} {m}: raw DTW mean, author's readouts re-run",
                                    AUTHOR_READOUTS_REIMPLEMENTATION[shape][m], a["raw"][m], unit="m",
                                    note="independent re-implementation, FK tip"))
        for m in MODES:
            out.append(stat_row(f"{shape} {m}: Z max-delta", THESIS_RESULTS["z_max_delta_mm"][shape][m],
                                a["z_max_delta_mm"][m], np.max, unit="mm",
                                note="max over trials, bootstrap interval"))
        w = a["welch"]
        better = float(np.mean(a["raw"]["parallel"])) < float(np.mean(a["raw"]["serial"]))
        ok = better and w.p < 0.05
        out.append(Row(f"{shape}: Welch t-test parallel vs serial (raw DTW)", "parallel better", w.t,
                       float("nan"), float("nan"),
                       ("agrees" if ok else "differs") + f" (t = {w.t:.2f}, p = {w.p:.2g}, df = {w.df:.1f})"))
    return out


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


def write(result, analysis: dict, folder: str | Path, extra_sections=()) -> tuple[Path, Path]:
    """Write report.md and report.json for one run."""
    cfg = result.config
    store = result.store
    header = {
        "backend": cfg.backend, "liquids": cfg.liquids, "readouts": cfg.readouts,
        "teacher": "author's readouts' own" if cfg.readouts == "author" else
                   ("author's V-REP joints" if cfg.teacher == "vrep" else f"our IK (pen orientation '{cfg.ik}')"),
        "shapes": list(cfg.shapes), "training trials per liquid": 0 if cfg.readouts == "author" else cfg.train_trials,
        "test trials per mode": cfg.test_trials, "steps": cfg.steps, "noise sigma (nA)": cfg.noise_sigma,
        "wall time (s)": round(result.seconds, 1), "results": str(store.folder),
        "git revision": store.manifest.get("git_revision"),
        "liquid seeds": {s: [sp.meta.get("seeds") for sp in st.specs] for s, st in result.experiment.shapes.items()},
    }
    sections = [("Training fit", training_section(result)),
                ("How the numbers were computed",
                 "Tip by forward kinematics of the commanded joints. DTW (thesis sections 2.3.7 and 5.2.7; the "
                 "author's IJCNN2016_figures_generator.ipynb): all trials of a "
                 "shape translated by one offset so parallel trial 0 starts at the shape's first point; cost of "
                 "the shape's XY points against the pen's XY; normalised by the largest of the shape's trials. "
                 "Z max-delta: largest |z - z_start| over all trials of a mode (mm). Verdict: `agrees` when "
                 "the thesis's value is inside our 95 % interval (t interval of the mean; bootstrap for maxima).")]
    sections += list(extra_sections)
    return write_report(folder, "Chapter 5: parallel vs serial ensembles of liquids", header, rows(result, analysis),
                        sections)
