"""Chapter 4: Baxter draws four lines with a liquid as a central pattern generator (thesis section 4.2).

``CHAPTER`` is the chapter as a command (``python -m chapters.ch4``); see README.md beside this file.
"""

from lsmarm.experiment import Chapter

from . import outputs as _outputs
from .config import Ch4Config


def _experiment(config, author_data=None):
    from .experiment import Ch4Experiment

    return Ch4Experiment(config, author_data)


CHAPTER = Chapter(
    prog="python -m chapters.ch4",
    description="Chapter 4 of the thesis: Baxter draws four lines with a liquid as a central pattern generator "
                "(report and figures in figures/ch4/).",
    config=Ch4Config, presets=_outputs.PRESETS, experiment=_experiment,
    outputs=_outputs.outputs, folder=_outputs.folder, combine=_outputs.combine)
