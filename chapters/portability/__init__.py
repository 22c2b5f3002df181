"""The portability study: chapter 5's square on SpiNNaker's fixed-point arithmetic (``make spinnaker``)
and the export of the square controller (``make export``, :mod:`.export`). See README.md beside this file."""

from pathlib import Path

from lsmarm.experiment import Chapter

from .config import STUDY, PortabilityConfig


def _experiment(config, author_data=None):
    from .experiment import Study

    return Study(config, author_data)


def _outputs(result, folder, figures=True):
    from .report import outputs

    return outputs(result, folder, figures)


CHAPTER = Chapter(
    prog="python -m chapters.portability",
    description="The SpiNNaker portability study: the chapter-5 square, five liquids, parallel, in rows (a) native "
                "bee, (b) native spinnaker semantics, (c) the emulator with (b)'s readouts, (d) the emulator "
                "retrained (report in figures/spinnaker/).",
    config=PortabilityConfig, presets={"study": STUDY}, experiment=_experiment, outputs=_outputs,
    folder=lambda config, preset, base=None: Path(base) if base else
    Path("figures/spinnaker") / config.variant(STUDY))
