"""Chapter 4's outputs of a run: figures, report, Baxter playback files (what ``make chapter4`` writes)."""

from __future__ import annotations

from pathlib import Path

from chapters.reporting import seed_combiner
from lsmarm.experiment import Outputs, RunResult

from .config import BRIAN2, DEMO, THESIS, Ch4Config

PRESETS = {"thesis": THESIS, "demo": DEMO, "brian2": BRIAN2}


def folder(config: Ch4Config, preset: str, base: str | None = None) -> Path:
    """figures/ch4 (figures/ch4/demo, figures/ch4/brian2 for the other presets), with a sub-folder named after
    any other change to the preset (``origin-x-0.3_seed-3``), so a variant never overwrites the thesis run's
    report."""
    out = Path(base or ("figures/ch4" if preset == "thesis" else f"figures/ch4/{preset}"))
    variant = config.variant(PRESETS[preset])
    return out / variant if variant and base is None else out


def outputs(result: RunResult, folder: Path, figures: bool = True) -> Outputs:
    """Analyse the run, write the figures (unless ``figures`` is False), the playback files and the report."""
    import numpy as np

    from . import experiment, report
    from . import figures as figs

    folder = Path(folder)
    analysis = experiment.analyse(result)
    res = Outputs()
    playback = experiment.export_playback(analysis, folder)
    sections = [("Real robot", "The best trial of each line (smallest mean error of the thesis-sized sample among "
                 "the trials whose joints stay inside the URDF limits) as a Baxter SDK "
                 "joint_position_file_playback.py file:\n\n" + "\n".join(
                     f"- line {k}: trial {t}, `{p}`" if p is not None else
                     f"- line {k}: no file (every trial leaves the joint limits)" for k, (t, p) in playback.items()))]
    res.files += [p for _, p in playback.values() if p is not None]
    if figures:
        paths = figs.make_all(result, analysis, folder)
        res.files += paths
        res.lines.append(f"{len(paths)} figure files in {folder}/")
    res.rows = report.rows(result, analysis)
    md, js = report.write(result, analysis, folder, sections, report_rows=res.rows)
    res.files += [md, js]
    n = analysis["n"]
    for k, a in analysis["lines"].items():
        lags = experiment.mean_lag_ms(a, np.arange(n))
        res.lines.append(f"line {k}: mean error {1000 * a['tip_err'][:n].mean():6.2f} mm (n {n}), largest normalised "
                         f"joint error {np.median(a['nrmse'][:n], axis=0).max():.3f}, lag per joint "
                         f"{' / '.join(f'{v:g}' for v in lags)} ms")
    for r in res.rows:
        if r.kind == "claim" or r.kind == "comparison":
            res.lines.append(f"{r.quantity}: {r.verdict.split(':')[0]}")
    res.lines.append(f"report: {md} (and {js.name})")
    return res


combine = seed_combiner("Chapter 4")
"""``--seeds``: every conclusion's verdict per root seed (figures/ch4/seeds.{md,json})."""
