"""Chapter 3's outputs of a run: figures and report (what ``make chapter3`` writes)."""

from __future__ import annotations

from pathlib import Path

from chapters.reporting import seed_combiner
from lsmarm.bench import machine_line as machine
from lsmarm.experiment import Outputs, RunResult

from .config import BRIAN2, DEMO, HOLD, THESIS, Ch3Config

PRESETS = {"thesis": THESIS, "hold": HOLD, "demo": DEMO, "brian2": BRIAN2}


def folder(config: Ch3Config, preset: str, base: str | None = None) -> Path:
    """figures/ch3 (figures/ch3/<preset> for the other presets), with a sub-folder named after any other change
    to the preset, so a variant never overwrites the thesis run's report."""
    out = Path(base or ("figures/ch3" if preset == "thesis" else f"figures/ch3/{preset}"))
    variant = config.variant(PRESETS[preset])
    return out / variant if variant and base is None else out


def outputs(result: RunResult, folder: Path, figures: bool = True) -> Outputs:
    """Analyse the run, write the figures (unless ``figures`` is False) and the report."""
    from . import experiment, report
    from . import figures as figs

    folder = Path(folder)
    a = experiment.analyse(result)
    res = Outputs()
    if figures:
        paths = figs.make_all(result, a, folder)
        res.files += paths
        res.lines.append(f"{len(paths)} figure files in {folder}/")
    res.rows = report.rows(result, a)
    md, js = report.write(result, a, folder, res.rows, machine())
    res.files += [md, js]
    for s, d in a["group1"].items():
        v = d["cells"][(1.0, 0)]["all"]
        res.lines.append(f"Set {s}: cumulative NCE {v.mean():.4f} +- {experiment.sem(v):.4f} (1x, intact, n {v.size})")
    for r in res.rows:
        if r.kind in ("claim", "comparison"):
            res.lines.append(f"{r.quantity}: {r.verdict.split(':')[0]}")
    res.lines.append(f"report: {md} (and {js.name})")
    return res


combine = seed_combiner("Chapter 3")
"""``--seeds``: every conclusion's verdict per root seed (figures/ch3/seeds.{md,json})."""
