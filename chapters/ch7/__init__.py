"""Chapter 7: chapter 6's Modular and Monolithic ensembles under decimation of connections, neurons and
whole columns.

``CHAPTER`` is the chapter as a command (``python -m chapters.ch7``); see README.md beside this file.
"""

from lsmarm.experiment import Chapter

from . import outputs as _outputs
from .config import Ch7Config


def _experiment(config, author_data=None):
    from .experiment import Ch7Experiment

    return Ch7Experiment(config, author_data)


CHAPTER = Chapter(
    prog="python -m chapters.ch7",
    description="Chapter 7 of the thesis: chapter 6's Modular and Monolithic ensembles drawing the square with "
                "Baxter while their connections, neurons or whole columns are decimated (Tables 7.1-7.4, report "
                "and figures in figures/ch7/).",
    config=Ch7Config, presets=_outputs.PRESETS, experiment=_experiment,
    outputs=_outputs.outputs, folder=_outputs.folder, combine=_outputs.combine)
