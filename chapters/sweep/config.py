"""The sweep's configuration: how many random reservoirs, the ranges they are drawn over, and the trial
counts each is trained and tested with (thesis section 8.3's future work: liquid parameters explored
Monte-Carlo style).

A reservoir is an ensemble of ``liquids`` fresh Maass liquids of ``neurons`` neurons each (a grid of
``neurons / 30`` x 5 x 6; the input code has ``neurons / 4`` neurons per joint, as chapter 5's 150 for
600), connection length constant ``lam``, connection probabilities C x ``c_scale`` (at most 1) and mean
weights A x ``w_scale`` of every connection type, and noise current ``noise`` (training and tests). Each
is trained (ridge readouts, chapter 5's teacher forcing) and tested in parallel mode on the chapter-5
square; its cost is the mean raw DTW (m) of its test trials. The ``confirm_top`` reservoirs with the
lowest mean are tested again on fresh trials beside the author's five square liquids (trained the
same way), so the best-found comparison is not biased by the selection.

Draws: reservoir r's parameters come from ``spawn_generators([seed, key], reservoirs)[r]`` and liquid k's
structure from ``spawn_generators([seed, key, r], liquids)[k]``: child r of a SeedSequence does not
depend on how many children are drawn, so a smaller sweep is the first reservoirs of a larger one.
"""

from __future__ import annotations

from dataclasses import dataclass

from lsmarm.experiment import ChapterConfig, param
from lsmarm.tasks import SHAPES

PARAMETERS = ("neurons", "lam", "c_scale", "w_scale", "noise", "liquids")
"""The drawn characteristics of a reservoir."""

UNITS = {"neurons": "neurons per liquid", "lam": "grid units", "c_scale": "x C", "w_scale": "x A",
         "noise": "nA", "liquids": "parallel liquids"}


@dataclass(frozen=True)
class SweepConfig(ChapterConfig):
    """One sweep; ``python -m chapters.sweep --help`` lists the fields with their units and ranges."""

    reservoirs: int = param(1000, "random reservoirs drawn", low=1, high=1000000)
    shapes: tuple = param(("square",), "shapes each reservoir draws (chapter 5's)", choices=SHAPES)
    train_trials: int = param(20, "teacher-forced training trials per liquid", low=1, high=10000)
    test_trials: int = param(10, "closed-loop test trials per reservoir and shape", low=2, high=10000)
    steps: int = param(2000, "closed-loop steps per test trial (2 ms each)", low=10, high=100000)
    train_steps: int = param(1000, "teacher samples used for training", low=10, high=1000)
    alpha: float = param(1.0, "ridge penalty of the readouts", low=0.0, high=1e12)
    neurons_min: int = param(240, "fewest neurons per liquid (a multiple of 60)", low=60, high=6000)
    neurons_max: int = param(1200, "most neurons per liquid (a multiple of 60)", low=60, high=6000)
    lam_min: float = param(0.6, "smallest connection length constant lambda (log-uniform)", unit="grid units",
                           low=0.0, low_open=True, high=100.0)
    lam_max: float = param(3.0, "largest lambda", unit="grid units", low=0.0, low_open=True, high=100.0)
    c_scale_min: float = param(0.25, "smallest factor on every connection probability C (log-uniform; C capped at 1)",
                               low=0.0, low_open=True, high=100.0)
    c_scale_max: float = param(2.5, "largest factor on C", low=0.0, low_open=True, high=100.0)
    w_scale_min: float = param(0.25, "smallest factor on every mean weight A (log-uniform)", low=0.0, low_open=True,
                               high=100.0)
    w_scale_max: float = param(4.0, "largest factor on A", low=0.0, low_open=True, high=100.0)
    noise_min: float = param(0.0, "smallest noise current sigma (uniform)", unit="nA", low=0.0, high=100.0)
    noise_max: float = param(3.0, "largest noise current sigma", unit="nA", low=0.0, high=100.0)
    liquids_min: int = param(1, "fewest parallel liquids", low=1, high=10)
    liquids_max: int = param(5, "most parallel liquids", low=1, high=10)
    confirm_top: int = param(5, "best reservoirs tested again on fresh trials beside the author's liquids",
                             low=0, high=1000)
    confirm_trials: int = param(30, "fresh test trials of each confirmed reservoir and of the author's liquids",
                                low=2, high=100000)
    seed: int = param(0, "root seed of every draw", low=0, high=2 ** 32 - 1)

    def check(self) -> None:
        for lo, hi in (("neurons_min", "neurons_max"), ("lam_min", "lam_max"), ("c_scale_min", "c_scale_max"),
                       ("w_scale_min", "w_scale_max"), ("noise_min", "noise_max"), ("liquids_min", "liquids_max")):
            if getattr(self, lo) > getattr(self, hi):
                raise ValueError(f"{lo}={getattr(self, lo)} must not exceed {hi}={getattr(self, hi)}")
        for name in ("neurons_min", "neurons_max"):
            if getattr(self, name) % 60:
                raise ValueError(f"{name}={getattr(self, name)} must be a multiple of 60 (a grid of n/30 x 5 x 6 and "
                                 "an input code of n/4 neurons per joint)")
        if self.confirm_top > self.reservoirs:
            raise ValueError(f"confirm_top={self.confirm_top} must not exceed reservoirs={self.reservoirs}")


SWEEP = SweepConfig()
DEMO = SweepConfig(reservoirs=40, confirm_top=3, confirm_trials=20)
"""The reduced sweep: the first 40 reservoirs of the full one, at its trial counts (so its time per reservoir
projects the full sweep's)."""
