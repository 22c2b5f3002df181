"""The whole thesis in one command (``make thesis``): every chapter (3-7) and the SpiNNaker portability
study at the thesis's counts, each through its own command (so each resumes through its own result
stores), then one top-level report, ``figures/thesis/report.md`` and ``.json``: every verdict row of
every chapter, the conclusions that hold and those that do not, each chapter's wall time and the
whole's, and the machine. A chapter that is missing or fails is reported, not fatal.
"""

from pathlib import Path

from lsmarm.experiment import Chapter

from .config import DEMO, THESIS, ThesisConfig

PRESETS = {"thesis": THESIS, "demo": DEMO}


def _experiment(config, author_data=None):
    from .experiment import ThesisExperiment

    return ThesisExperiment(config, author_data)


def _outputs(result, folder, figures=True):
    from .report import outputs

    return outputs(result, folder, figures)


def folder(config: ThesisConfig, preset: str, base: str | None = None) -> Path:
    """figures/thesis (figures/thesis/demo for the demo), with a sub-folder named after any other change."""
    out = Path(base or ("figures/thesis/demo" if preset == "demo" else "figures/thesis"))
    variant = config.variant(PRESETS[preset])
    return out / variant if variant and base is None else out


CHAPTER = Chapter(
    prog="python -m chapters.thesis",
    description="The whole thesis: chapters 3-7 and the SpiNNaker portability study at the thesis's counts, each "
                "resuming through its result stores, then the top-level report (figures/thesis/report.md, .json).",
    config=ThesisConfig, presets=PRESETS, experiment=_experiment, outputs=_outputs, folder=folder)
