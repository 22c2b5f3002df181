"""Chapter 6: Modular and Monolithic ensembles of liquids drawing the square under noise.

``CHAPTER`` is the chapter as a command (``python -m chapters.ch6``); see README.md beside this file.
"""

from lsmarm.experiment import Chapter

from . import outputs as _outputs
from .config import Ch6Config


def _experiment(config, author_data=None):
    from .experiment import Ch6Experiment

    return Ch6Experiment(config, author_data)


CHAPTER = Chapter(
    prog="python -m chapters.ch6",
    description="Chapter 6 of the thesis: Modular and Monolithic ensembles of liquids drawing the square with "
                "Baxter under noise levels A_noise 1.0-2.0 (report and figures in figures/ch6/).",
    config=Ch6Config, presets=_outputs.PRESETS, experiment=_experiment,
    outputs=_outputs.outputs, folder=_outputs.folder, combine=_outputs.combine)
