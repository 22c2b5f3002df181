"""Chapter 4 configuration: the thesis's numbers (thesis section 4.2) and, where the text is silent, our
choices, each stated with its reason in chapters/ch4/README.md and in the report's header.

``THESIS_RESULTS`` holds what the thesis says about its results, typed from its text so the report can
put ours beside it; nothing of ours is ever taken from here. Chapter 4 reports no numbers about its
results (section 4.3 is qualitative): its statements become claims decided by computed tests whose
bounds are :data:`BOUNDS`.
"""

from __future__ import annotations

from dataclasses import dataclass

from lsmarm.experiment import ChapterConfig, param

LINES = (1, 2, 3, 4)

THESIS_LINES = {
    1: ((0.25, 0.08), (0.00, 0.17)),
    2: ((0.08, 0.20), (-0.08, 0.20)),
    3: ((-0.03, 0.25), (-0.03, 0.08)),
    4: ((-0.25, 0.17), (-0.13, 0.00)),
}
"""Start and end (x, y) in m of the four lines as section 4.2.1 lists them ("approximated": the
chapter-3 lines divided by 3, rounded to 2 decimals)."""

THESIS_RESULTS = {
    "train_trials_per_line": 200,   # section 4.2.6: "200 trials ... for each trajectory ... totalling 800"
    "test_trials_per_line": 10,     # section 4.2.6
    "input_neurons": 300,           # section 4.2.2: "the 300 input neurons available"
    "input_gain_nA": 105.0,         # section 4.2.2: "an input gain mean value of 105nA"
    "current_scale": 0.1,           # section 4.2.2: i_noise and i_offset "ten times smaller"
    "claims": {
        "follow": "in most of the cases the LSM was able to follow the joint curve very closely (4.3, Figure 4.4)",
        "lag": "only in the second row (trajectory 2) the LSM had a constant bias in the form of a time delay "
               "for all joints (4.3, Figure 4.4)",
        "recover": "even with jerky movements in the middle of the trajectories the system is able to recover "
                   "(4.3, Figure 4.5)",
        "accumulate": "as the time passes during the simulation the error does not accumulate (4.3, Figure 4.6)",
        "line1": "in the case of trajectory 1, it presents almost the same initial and final value (4.3, "
                 "Figure 4.6)",
        "repeat": "the system robustly generated trajectories with a good repeatability as could be seen in the "
                  "results of ten trials (4.4, Figure 4.5)",
        "chapter3": "if the Figures 4.5 and 3.19 are compared, it is easy to see the steady increase in the error "
                    "when the LSM controller from Chapter 3 was used (4.3); chapter 3 (3.3.1.1): error below 2 cm "
                    "before 250 ms, then a distinct linear growth",
    },
}
"""What the thesis says about chapter 4's results (typed from its text; nothing of ours comes from here)."""

BOUNDS = {
    "follow_nrmse": 0.10,
    "lag_min_ms": 10.0,
    "lag_spread_ms": 20.0,
    "lag_search_ms": 100.0,
    "jerk_factor": 2.0,
    "recover_mm": 5.0,
    "recover_ms": 100.0,
    "recover_fraction": 0.9,
    "accumulate_slope": 0.0,
    "end_window_ms": 20.0,
    "line1_ratio": 2.0,
    "repeat_fraction": 0.05,
}
"""The bounds of the computed tests that decide the chapter's claims (the report's rows define each;
chosen before the runs, from what the thesis's words and figures can mean; README.md gives the reasons).

follow_nrmse: a joint curve follows its teacher when its RMS error is at most this fraction of the
joint's excursion. lag_min_ms / lag_spread_ms: a line lags by a constant delay when every joint's lag is
at least lag_min_ms and the four lags lie within lag_spread_ms of each other (lags searched within
+-lag_search_ms). jerk_factor: a jerky moment is a 2 ms step in which the pen moves more than this
times the teacher's largest step; recover_mm / recover_ms: it recovers when the pen is back within
recover_mm of the line within recover_ms; recover_fraction: the share of jerky moments that must
recover. accumulate_slope: the error accumulates when the slope of its mean over the second half of the
movement (% of the line's length per 100 ms) exceeds this (chapter 3's error "has a distinct linear growth"
there, section 3.3.1.1). end_window_ms / line1_ratio: line 1's starting and
final errors (means over the first and last end_window_ms of generated samples) agree within this
factor. repeat_fraction: trials repeat when their RMS spread about the trials' mean path is at most
this fraction of the line's length."""

BACKENDS = ("native", "brian2", "reference")
LOOPS = ("kernel", "host")


@dataclass(frozen=True)
class Ch4Config(ChapterConfig):
    """One chapter-4 run; the defaults are the thesis's counts (section 4.2) and our stated choices
    (README.md). ``python -m chapters.ch4 --help`` lists the fields with their units and allowed values."""

    lines: tuple = param(LINES, "lines to learn and draw (all four share one readout)", choices=LINES)
    origin_x: float = param(-0.40, "table x of the chapter-3 shoulder (the lines' origin), world frame", unit="m",
                            low=-1.0, high=1.0)
    origin_y: float = param(0.30, "table y of the chapter-3 shoulder (the lines' origin), world frame", unit="m",
                            low=-1.0, high=1.0)
    movement_ms: float = param(500.0, "movement time of every line (the thesis does not state it; chapter 3's "
                               "baseline)", unit="ms", low=20.0, high=4000.0)
    train_trials: int = param(200, "teacher-forced training trials per line", low=1, high=10000)
    test_trials: int = param(10, "closed-loop test trials per line (the thesis-sized sample the figures show)",
                             low=2, high=10000, flag="--trials")
    large_trials: int = param(50, "trials per line of the large run the claims are resampled from (its first "
                              "test_trials are the thesis-sized sample; 0 = none)", low=0, high=100000)
    per_joint: int = param(75, "input neurons per joint (4 joints)", low=2, high=150)
    amplitude: float = param(105.0, "input weight amplitude", unit="nA", low=0.0, high=10000.0)
    current_scale: float = param(0.1, "factor on chapter 3's i_noise (1 nA) and i_offset (13.5-14.5 nA)",
                                 low=0.0, high=10.0)
    x_noise: float = param(0.1, "SD of the noise added to the readout's training states (chapter 3's noisy OLS)",
                           low=0.0, high=10.0)
    y_noise: float = param(0.01, "SD of the noise added to the readout's training targets", low=0.0, high=10.0)
    input_noise: bool = param(True, "training input noise (randint(-1, 2) on every input group's index)")
    liquid_seed: int = param(93200, "structure seed of chapter 3's liquid", low=0, high=2 ** 32 - 1)
    backend: str = param("native", "simulator", choices=BACKENDS)
    seed: int = param(0, "root seed of every derived seed", low=0, high=2 ** 32 - 1)
    chapter3: bool = param(True, "also run our chapter-3 Set B reference (the comparison of section 4.3)")
    loop: str = param("kernel", "closed loop: the per-line bias and gain folded into the readout so the joint-position "
                      "loop runs on the backend's own path (the native kernel's C++ loop), or the generic host path "
                      "with a raw-joint input map (the same outputs to rounding)", choices=LOOPS)

    def check(self) -> None:
        rows = self.train_trials * len(self.lines) * (int(round(self.movement_ms / 2.0)) - 1)
        if rows < 601:
            raise ValueError(f"train_trials={self.train_trials} x {len(self.lines)} line(s) of movement_ms="
                             f"{self.movement_ms:g} give {rows} training rows: the readout's least squares needs at "
                             "least 601 (600 states and the intercept)")
        if 0 < self.large_trials < 2 * self.test_trials:
            raise ValueError(f"large_trials={self.large_trials} must be 0 or at least twice test_trials="
                             f"{self.test_trials} (the claims are resampled in test_trials-sized samples)")


THESIS = Ch4Config()
DEMO = Ch4Config(train_trials=20, test_trials=4, large_trials=0)
BRIAN2 = Ch4Config(backend="brian2", train_trials=3, test_trials=2, large_trials=0, chapter3=False)
"""Brian2 at reduced counts: the thesis's simulator family (section 4.2.3), 3 training trials per line and
2 tests per line (Brian2 runs a 250-step trial in about a tenth of a second once compiled)."""
