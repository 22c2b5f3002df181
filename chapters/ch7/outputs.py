"""Chapter 7's outputs of a run: figures and report (what ``make chapter7`` writes)."""

from __future__ import annotations

from pathlib import Path

from chapters.reporting import seed_combiner
from lsmarm.experiment import Outputs, RunResult

from .config import DEMO, THESIS, Ch7Config

PRESETS = {"thesis": THESIS, "demo": DEMO}


def folder(config: Ch7Config, preset: str, base: str | None = None) -> Path:
    """figures/ch7 (figures/ch7/demo for the demo), with a sub-folder for the author's readouts, and one
    named after any other change to the preset (``seed-3_error-bars-author``), so a variant never
    overwrites the thesis run's report."""
    out = Path(base or ("figures/ch7/demo" if preset == "demo" else "figures/ch7"))
    ignore: tuple = ("readouts",)
    if config.readouts == "author":
        out = out / "author-readouts"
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
    for r in res.rows:
        if r.kind == "comparison" and r.thesis is not None:
            res.lines.append(f"{r.quantity.split(':')[0]:40s} thesis {r.thesis:28s} | ours {r.ours:28s} | "
                             f"{r.verdict.split(' (')[0]}")
        elif r.kind == "claim":
            res.lines.append(f"claim: {r.quantity}: {r.verdict}")
    res.lines.append(f"report: {md} (and {js.name})")
    return res


combine = seed_combiner("Chapter 7")
"""``--seeds``: every conclusion's verdict per root seed (figures/ch7/seeds.{md,json})."""
