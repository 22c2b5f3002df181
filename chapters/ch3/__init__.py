"""Chapter 3: a liquid learns to drive the torque-controlled planar 2-DOF arm (thesis sections 3.2-3.3).

``CHAPTER`` is the chapter as a command (``python -m chapters.ch3``); see README.md beside this file.
"""

from lsmarm.experiment import Chapter

from . import outputs as _outputs
from .config import Ch3Config


def _experiment(config, author_data=None):
    from .experiment import Ch3Experiment

    return Ch3Experiment(config, author_data)


CHAPTER = Chapter(
    prog="python -m chapters.ch3",
    description="Chapter 3 of the thesis: the torque-controlled 2-DOF arm, parameter sets A-M (report and figures "
                "in figures/ch3/).",
    config=Ch3Config, presets=_outputs.PRESETS, experiment=_experiment,
    outputs=_outputs.outputs, folder=_outputs.folder, combine=_outputs.combine)
