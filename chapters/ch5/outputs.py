"""Chapter 5's outputs of a run: figures, report, MuJoCo replay (what ``make chapter5`` writes)."""

from __future__ import annotations

import functools
from pathlib import Path

from chapters.reporting import seed_combiner
from lsmarm.experiment import Outputs, RunResult

from .config import DEMO, THESIS, Ch5Config

PRESETS = {"thesis": THESIS, "demo": DEMO}


def folder(config: Ch5Config, preset: str, base: str | None = None) -> Path:
    """figures/ch5 (figures/demo for the demo), with a sub-folder for the author's readouts or the
    V-REP teacher, and one named after any other change to the preset (``ik-vertical_seed-3``), so
    a variant never overwrites the thesis run's report."""
    out = Path(base or ("figures/demo" if preset == "demo" else "figures/ch5"))
    if config.readouts == "author":
        out = out / "author-readouts"
    elif config.teacher == "vrep":
        out = out / "vrep-teacher"
    variant = config.variant(PRESETS[preset], ignore=("readouts", "teacher"))
    return out / variant if variant and base is None else out


def outputs(result: RunResult, folder: Path, figures: bool = True) -> Outputs:
    """Analyse the run, write the figures (unless ``figures`` is False) and the report."""
    from . import experiment, report
    from . import figures as figs

    analysis = experiment.analyse(result)
    replay = functools.partial(experiment.extra_outputs, result, analysis, folder, result.experiment.author_data)
    res = Outputs()
    if figures:  # the MuJoCo replay (one process, seconds) runs in the figure pool beside the figures
        paths, warnings, (extra,) = figs.make_all(result, analysis, folder, also=[replay])
    else:
        extra = replay()
    sections = list(extra.get("sections", []))
    if figures:
        if warnings:
            sections.append(("Warnings", "\n".join(f"- {w}" for w in warnings)))
        res.files += paths
        res.lines.append(f"{len(paths)} figure files in {folder}/")
    res.rows = report.rows(result, analysis)
    md, js = report.write(result, analysis, folder, sections, report_rows=res.rows)
    res.files += [md, js]
    for shape, a in analysis.items():
        for m in experiment.MODES:
            from .config import GOOD_DTW_M

            good = 100 * (a["raw_all"][m] < GOOD_DTW_M[shape]).mean()
            res.lines.append(f"{shape:9s} {m:8s}: raw DTW mean {a['raw'][m].mean():7.2f} m (n {a['n']}), "
                             f"{a['raw_all'][m].mean():7.2f} m (N {a['N']}, {good:.0f} % good), normalised "
                             f"{a['norm'][m].mean():.2f}, Z max-delta {a['z_max_delta_mm'][m].max():.2f} mm")
    res.lines.append(f"report: {md} (and {js.name})")
    return res


combine = seed_combiner("Chapter 5")
"""``--seeds``: every conclusion's verdict per root seed (figures/ch5/seeds.{md,json})."""
