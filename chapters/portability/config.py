"""The portability study's configuration: which trial counts, which root seed.

The study runs chapter 5's square (thesis section 5.2: five liquids, parallel mode) in four rows
(see :mod:`chapters.portability.experiment`); its counts are the study's own (the thesis ran no
SpiNNaker experiment): 100 training trials per liquid and 20 closed-loop tests per row, or with
``quick`` 10 and 4 (a smoke run).
"""

from __future__ import annotations

from dataclasses import dataclass

from lsmarm.experiment import ChapterConfig, param


@dataclass(frozen=True)
class PortabilityConfig(ChapterConfig):
    """One run of the portability study."""

    quick: bool = param(False, "a smoke run: 10 training trials per liquid and 4 tests per row")
    seed: int = param(0, "root seed of every derived seed", low=0, high=2 ** 32 - 1)

    @property
    def train_trials(self) -> int:
        return 10 if self.quick else 100

    @property
    def test_trials(self) -> int:
        return 4 if self.quick else 20


STUDY = PortabilityConfig()
