"""Chapter 6 configuration: the thesis's numbers (thesis sections 6.2-6.3) and the author's ICONIP2016
code where the text leaves them out (methods: chapters/ch6/README.md).

``THESIS_RESULTS`` are the values the thesis reports, typed from its text and figures so the report
can put ours beside them; nothing of ours is ever taken from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from lsmarm.experiment import INPUT_NOISE, ChapterConfig, param

SYSTEMS = ("modular", "monolithic")
"""Modular: five liquids, each with its own readout, all fed the mean output (thesis Figure 6.1, the
chapter-5 parallel ensemble); Monolithic: one readout over the five liquids' states (Figure 6.2)."""

THESIS_LEVELS = tuple(round(1.0 + 0.1 * k, 1) for k in range(11))
"""A_noise = 1.0, 1.1, ..., 2.0 (section 6.2.2: noise levels of 100 % to 200 %)."""

FIGURE_6_5_LEVELS = (1.0, 1.5, 2.0)
"""The levels of Figure 6.5a-c; Figures 6.6 and 6.7 show the highest one (2.0)."""

THESIS_RESULTS = {
    # raw DTW means (m) over 100 trials at A_noise 1.0: cell 15 of the author's
    # ICONIP2016_figures_generator.ipynb prints 30.9336093283 and 18.9448769522 (the values behind
    # Figure 6.8's first points)
    "dtw_mean_1": {"modular": 30.93, "monolithic": 18.94},
    # how much lower the Monolithic mean is at A_noise 1.0 (%): 38.76 in the same cell; section 6.3's
    # text says "about 39 %"
    "monolithic_lower_pct": 38.76,
    # Figure 6.8's means (m), read off the plot to about +-1 m (the same plot is the output of cell 16
    # of ICONIP2016_figures_generator.ipynb); the 1.0 points are cell 15's values
    "figure_6_8": {
        "modular": {1.0: 30.93, 1.1: 27.0, 1.2: 31.0, 1.3: 32.0, 1.4: 36.0, 1.5: 46.0, 1.6: 51.0, 1.7: 64.0,
                    1.8: 70.0, 1.9: 89.0, 2.0: 94.0},
        "monolithic": {1.0: 18.94, 1.1: 24.0, 1.2: 38.0, 1.3: 42.0, 1.4: 53.0, 1.5: 59.0, 1.6: 75.0, 1.7: 82.0,
                       1.8: 91.0, 1.9: 100.0, 2.0: 107.0},
    },
    # trials with a raw DTW of 50 m or more among the 100 at A_noise 1.0, counted off Figure 6.5a's
    # bottom plot (Modular: ten at ~120 m and one at ~75 m; Monolithic: six at 118-140 m and three at
    # 70-78 m, among them trial 99, one of the ten drawn)
    "stuck_1": {"modular": 11, "monolithic": 9},
    # section 6.2.2: Delta V ~ 1.2 mV, SNR ~ (Delta V / A_noise)^2 from 1.44 (A_noise 1.0) to 0.36 (2.0)
    "delta_v_mv": 1.2,
    "snr": {1.0: 1.44, 2.0: 0.36},
    # section 6.3: "an almost constant behaviour up to Anoise=1.4"
    "modular_flat_until": 1.4,
    "trials_per_level": 100,
    "runs": 2200,
}
"""The numbers the thesis reports (typed from its text and figures; nothing of ours is ever taken from here)."""

STUCK_DTW_M = 50.0
"""A trial is *stuck* (section 6.3: the system "get[s] stuck into a value and needs noise to be able to
proceed") when its raw DTW is 50 m or more: Figure 6.5a's trials cost 5-35 m or 70-140 m, nothing between."""

FLAT_BAND = 0.20
"""Modular is *roughly flat* up to 1.4 when every level's mean from 1.1 to 1.4 lies within 20 % of the
mean at 1.0 (Figure 6.8's readings: -13 % to +16 %)."""

SLOPE_RATIO = (2.0 / 3.0, 1.5)
"""Slopes are *alike* when the ratio Modular / Monolithic of the least-squares slopes of the level means
over 1.4-2.0 lies in [2/3, 3/2] (Figure 6.8's readings: 1.07)."""

LINEAR_R2 = 0.9
"""Modular rises *about linearly* from 1.4 when a straight line explains at least 90 % of the variance of
its level means over 1.4-2.0 (Figure 6.8's readings: 0.98)."""

GRACEFUL_SHARE = 1.0 / 3.0
"""A system degrades *gracefully* when no step of 0.1 in A_noise raises its mean by more than a third of
its whole rise from the first to the last level (a catastrophic failure puts most of the rise in one
step; Figure 6.8's readings: at most 0.30 Modular, 0.18 Monolithic)."""

RECTANGLE = {"turn_deg": 300.0, "side_fraction": 0.3, "tolerance": 0.1, "coverage": 0.85}
"""A trial *draws a rectangle* when its pen path turns at least 300 degrees around the centre of its own
bounding box, both sides of that box are at least 30 % of the square's side, and the path passes within
10 % of the box's shorter side of at least 85 % of 160 points spread along the box's four sides (a
circle in its box covers 68 %; the author's chapter-5 V-REP squares: every complete parallel one 100 %,
every serial one 17-71 %; 85 % is about midway between a circle and a rectangle)."""
RECTANGLES_AT_MAX = 3
"""Modular *still draws rectangles* at the highest level when at least 3 of its trials do (Figure 6.5c
shows three among its ten)."""

Z_SHARE = 0.10
"""Z is *barely affected* when the largest |z - z_start| over a level's trials is at most 10 % of the
largest XY distance of the pen from its start over the same trials (Figures 6.6 and 6.7: a few mm
against ~0.1 m)."""

FIGURE_TRIALS = 10
"""Test trials per condition whose commanded joints are stored (Figure 6.4 draws them; every trial
stores its pen tip and its cost)."""

AUTHOR_READOUTS_REIMPLEMENTATION = {
    # raw DTW at A_noise 1.0 (m) an independent re-implementation of the author's pipeline (Bee step
    # order, the author's ICONIP2016 readouts, tip by forward kinematics instead of V-REP) measured
    "modular": {"mean": 28.9},
    "monolithic": {"mean": 28.6, "median": 13.8, "note": "two outliers"},
}

BACKENDS = ("native", "brian2", "spinnaker")
READOUTS = ("ours", "author")
IK_ORIENTATIONS = ("start", "vertical")
TEACHERS = ("ik", "vrep")


@dataclass(frozen=True)
class Ch6Config(ChapterConfig):
    """One chapter-6 run; the defaults are the thesis's counts (sections 6.2-6.3). ``python -m chapters.ch6
    --help`` lists the fields with their units and allowed values."""

    systems: tuple = param(SYSTEMS, "systems to train and test", choices=SYSTEMS)
    train_trials: int = param(100, "teacher-forced training trials per readout", low=1, high=10000)
    test_trials: int = param(100, "closed-loop test trials per level and system (the thesis's count)", low=2,
                             high=10000, flag="--trials")
    large_trials: int = param(0, "trials per system at the lowest level for the verdicts' resampling (its first "
                              "test_trials are the thesis-sized sample; 0 = none: the verdicts bootstrap the "
                              "test_trials, as at every other level)", low=0, high=100000)
    level_min: float = param(1.0, "lowest noise level A_noise (test sigma = A_noise x noise)", low=0.0, high=100.0)
    level_max: float = param(2.0, "highest noise level A_noise", low=0.0, high=100.0)
    level_step: float = param(0.1, "step between noise levels", low=0.0, high=100.0, low_open=True)
    noise_sigma: float = param(1.0, "noise current sigma of training, and the unit of A_noise", unit="nA", low=0.0,
                               high=100.0, flag="--noise")
    steps: int = param(2000, "closed-loop steps per test trial (2 ms each)", low=1, high=100000)
    train_steps: int = param(1000, "teacher samples used for training", low=10, high=1000)
    alpha: float = param(1.0, "ridge penalty of the readouts", low=0.0, high=1e12)
    backend: str = param("native", "simulator", choices=BACKENDS)
    readouts: str = param("ours", "train our readouts, or run the author's stored ICONIP2016 readouts on our liquids",
                          choices=READOUTS)
    seed: int = param(0, "root seed of every derived seed", low=0, high=2 ** 32 - 1)
    ik: str = param("start", "teacher pen orientation: the start pose's (as the author's V-REP trajectories) or "
                    "exactly vertical", choices=IK_ORIENTATIONS)
    teacher: str = param("ik", "train on our Baxter IK joints or the author's V-REP joints (author data)",
                         choices=TEACHERS)
    train_input: str = param("shared", "the Monolithic's training input noise: shared by the five liquids of a "
                             "trial, or drawn per liquid (as the author's separately simulated trials)",
                             choices=INPUT_NOISE)

    def check(self) -> None:
        if self.level_max < self.level_min:
            raise ValueError(f"level_max={self.level_max:g} must be at least level_min={self.level_min:g}")
        n = (self.level_max - self.level_min) / self.level_step
        if n > 200:
            raise ValueError(f"level_min={self.level_min:g}, level_max={self.level_max:g} and level_step="
                             f"{self.level_step:g} give {int(n) + 1} levels; allowed at most 201")
        if 0 < self.large_trials < 2 * self.test_trials:
            raise ValueError(f"large_trials={self.large_trials} must be 0 or at least twice test_trials="
                             f"{self.test_trials} (the verdicts draw test_trials-sized samples from it)")

    @property
    def levels(self) -> tuple:
        """The noise levels A_noise, from level_min by level_step up to level_max (rounded to 1e-6)."""
        n = int((self.level_max - self.level_min) / self.level_step + 1e-6)
        return tuple(round(self.level_min + k * self.level_step, 6) for k in range(n + 1))


THESIS = Ch6Config()
DEMO = Ch6Config(train_trials=20, test_trials=20, level_step=0.5)
