"""The portability study's configuration: trial counts, root seed, rows, the divergence threshold.

The study runs chapter 5's square (thesis section 5.2: five liquids, parallel mode) in paired rows
(see :mod:`chapters.portability.experiment`); its counts are the study's own (the thesis ran no
SpiNNaker experiment): 100 training trials per liquid and ``trials`` (100) paired closed-loop tests
per row, or with ``quick`` 10 and 4 (a smoke run).
"""

from __future__ import annotations

from dataclasses import dataclass

from lsmarm.experiment import ChapterConfig, param

ROW_NAMES = ("a", "b", "c", "d", "b-chip", "c-chip", "b-pop", "c-pop", "c-lat1", "c-lat2", "c-lat3", "c-lat4",
             "c-lat5", "c-loss")
"""Every row of the study (:data:`chapters.portability.experiment.ROWS` says what each is)."""


@dataclass(frozen=True)
class PortabilityConfig(ChapterConfig):
    """One run of the portability study."""

    quick: bool = param(False, "a smoke run: 10 training trials per liquid and 4 tests per row")
    seed: int = param(0, "root seed of every derived seed", low=0, high=2 ** 32 - 1)
    trials: int = param(100, "paired closed-loop test trials per row (without --quick)", low=2, high=100000)
    rows: tuple = param(ROW_NAMES, "the rows to run (a row needs the row whose readouts it uses)", choices=ROW_NAMES)
    divergence_mm: float = param(5.0, "a pair of trials diverges when its two pen-tip paths are ever farther apart",
                                 unit="mm", low=0.0, low_open=True, high=1000.0)
    packet_loss: float = param(0.01, "packet-loss probability of row c-loss", low=0.0, high=1.0, high_open=True)
    robustness: bool = param(True, "also run chapter 6's (A_noise 1.0, 1.5, 2.0) and chapter 7's (intact, 1 and 2 "
                                   "columns removed) key levels on the float kernel and the emulator (not with --quick)")

    def check(self) -> None:
        from .experiment import ROWS

        for r in self.rows:
            src = ROWS[r].get("readouts_of")
            if src is not None and src not in self.rows:
                raise ValueError(f"rows={list(self.rows)}: row {r!r} uses row {src!r}'s readouts; add {src!r}")

    @property
    def train_trials(self) -> int:
        return 10 if self.quick else 100

    @property
    def test_trials(self) -> int:
        return 4 if self.quick else int(self.trials)


STUDY = PortabilityConfig()
