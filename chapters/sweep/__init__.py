"""Section 8.3's future work at scale: random reservoirs (neurons per liquid, lambda, connection scales,
noise, parallel liquids) each trained and tested on the chapter-5 square, on the local pool or a Dask
cluster (``python -m chapters.sweep``, ``make sweep``); which characteristics predict a low DTW cost, the
best reservoirs against the author's liquids, the wall time and its projection on N workers. See
:mod:`chapters.sweep.config`."""

from lsmarm.experiment import Chapter

from . import outputs as _outputs
from .config import SweepConfig


def _experiment(config, author_data=None):
    from .experiment import SweepStudy

    return SweepStudy(config, author_data)


CHAPTER = Chapter(
    prog="python -m chapters.sweep",
    description="Random reservoirs on the chapter-5 square (thesis section 8.3's future work): rank correlations, "
                "held-out models, the best against the author's liquids, wall time and projection "
                "(report in figures/sweep/).",
    config=SweepConfig, presets=_outputs.PRESETS, experiment=_experiment, outputs=_outputs.outputs,
    folder=_outputs.folder)
