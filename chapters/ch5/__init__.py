"""Chapter 5: parallel vs serial ensembles of liquids drawing a square, a triangle and a circle.

``CHAPTER`` is the chapter as a command (``python -m chapters.ch5``); see README.md beside this file.
"""

from lsmarm.experiment import Chapter

from . import outputs as _outputs
from .config import Ch5Config


def _experiment(config, author_data=None):
    from .experiment import Ch5Experiment

    return Ch5Experiment(config, author_data)


CHAPTER = Chapter(
    prog="python -m chapters.ch5",
    description="Chapter 5 of the thesis: parallel vs serial ensembles of liquids drawing shapes with Baxter "
                "(report and figures in figures/ch5/).",
    config=Ch5Config, presets=_outputs.PRESETS, experiment=_experiment,
    outputs=_outputs.outputs, folder=_outputs.folder, combine=_outputs.combine)
