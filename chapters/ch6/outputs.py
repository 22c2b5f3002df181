"""Chapter 6's outputs of a run: figures and report (what ``make chapter6`` writes)."""

from __future__ import annotations

from pathlib import Path

from chapters.reporting import seed_combiner
from lsmarm.experiment import Outputs, RunResult

from .config import DEMO, THESIS, Ch6Config

PRESETS = {"thesis": THESIS, "demo": DEMO}

LEVEL_FIELDS = ("level_min", "level_max", "level_step")


def folder(config: Ch6Config, preset: str, base: str | None = None) -> Path:
    """figures/ch6 (figures/ch6/demo for the demo), with a sub-folder for the author's readouts (whatever
    levels they ran) or the V-REP teacher, and one named after any other change to the preset
    (``seed-3_trials-50``), so a variant never overwrites the thesis run's report."""
    out = Path(base or ("figures/ch6/demo" if preset == "demo" else "figures/ch6"))
    ignore: tuple = ("readouts", "teacher")
    if config.readouts == "author":
        out = out / "author-readouts"
        ignore += LEVEL_FIELDS
    elif config.teacher == "vrep":
        out = out / "vrep-teacher"
    variant = config.variant(PRESETS[preset], ignore=ignore)
    return out / variant if variant and base is None else out


def outputs(result: RunResult, folder: Path, figures: bool = True) -> Outputs:
    """Analyse the run, write the figures (unless ``figures`` is False) and the report."""
    from . import experiment, report
    from . import figures as figs

    analysis = experiment.analyse(result)
    res = Outputs()
    sections = []
    if figures:
        paths, warnings = figs.make_all(result, analysis, folder)
        if warnings:
            sections.append(("Warnings", "\n".join(f"- {w}" for w in warnings)))
        res.files += paths
        res.lines.append(f"{len(paths)} figure files in {folder}/")
    res.rows = report.rows(result, analysis)
    md, js = report.write(result, analysis, folder, sections, report_rows=res.rows)
    res.files += [md, js]
    for system in analysis["systems"]:
        lv, mean, sem, med = experiment.curve(analysis, system)
        res.lines.append(f"{system:10s}: raw DTW mean (median) per A_noise: " +
                         ", ".join(f"{a:g} {m:.1f} ({d:.1f})" for a, m, d in zip(lv, mean, med)))
    res.lines.append(f"report: {md} (and {js.name})")
    return res


combine = seed_combiner("Chapter 6")
"""``--seeds``: every conclusion's verdict per root seed (figures/ch6/seeds.{md,json})."""
