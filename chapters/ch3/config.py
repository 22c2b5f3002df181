"""Chapter 3 configuration: the thesis's parameter sets (Tables 3.1 and 3.2, section 3.2.5) and counts, and
where the text is silent, our stated choices (chapters/ch3/README.md).

``THESIS_RESULTS`` holds what the thesis says about its results, typed from its text so the report can
put ours beside it; nothing of ours is ever taken from here. Section 3.3 gives orderings, not NCE values:
each becomes a computed row.
"""

from __future__ import annotations

from dataclasses import dataclass

from lsmarm.experiment import ChapterConfig, param

LINES = (1, 2, 3, 4)
TORQUES = (4, 5)
ANGLES_TORQUES = (2, 3, 4, 5)
ALL_INPUTS = (0, 1, 2, 3, 4, 5)


@dataclass(frozen=True)
class SetSpec:
    """One parameter set: i_noise and i_offset as a factor of the default (1 nA, 13.5-14.5 nA), STP,
    proprioceptive delay (ms), the input groups with training index noise (0 x_dest, 1 y_dest, 2 theta1,
    3 theta2, 4 tau1, 5 tau2), movement time (ms) and experiment group."""

    scale: float
    stp: bool
    delay_ms: float
    noisy: tuple
    mt_ms: float = 500.0
    group: int = 1


SETS = {
    "A": SetSpec(0.01, True, 200.0, TORQUES),
    "B": SetSpec(0.1, True, 200.0, TORQUES),
    "C": SetSpec(1.0, True, 200.0, TORQUES),
    "D": SetSpec(1.0, False, 200.0, TORQUES),
    "E": SetSpec(0.1, True, 2000.0, TORQUES),  # Table 3.1 says Default; section 3.3.1.4 says B's (see e_scale)
    "F": SetSpec(0.1, True, 0.0, TORQUES),
    "G": SetSpec(0.1, True, 0.0, ANGLES_TORQUES),
    "H": SetSpec(0.01, True, 200.0, ALL_INPUTS),
    "I": SetSpec(0.01, False, 200.0, ALL_INPUTS),
    "J": SetSpec(0.01, True, 200.0, TORQUES, 1000.0, 2),
    "K": SetSpec(0.01, True, 400.0, ANGLES_TORQUES, 1000.0, 2),
    "L": SetSpec(0.1, True, 400.0, ANGLES_TORQUES, 1000.0, 2),
    "M": SetSpec(0.01, True, 800.0, ANGLES_TORQUES, 2000.0, 2),
}
"""Tables 3.1 (Group 1, A-I) and 3.2 (Group 2, J-M)."""

GROUP1 = tuple(k for k, v in SETS.items() if v.group == 1)
GROUP2 = tuple(k for k, v in SETS.items() if v.group == 2)
GENERALISATION_SETS = ("C", "D", "F", "G", "H", "I")
"""Section 3.3.1.5 and Figure 3.26 (section 3.2.5.1 also names Set A; the results figure shows these six)."""

THESIS_RESULTS = {
    "train_trials_per_line": 20,      # section 3.2.5
    "test_trials": 50,                # section 3.2.5.1
    "noise_levels": (1.0, 2.0, 10.0),  # section 3.2.5.1: 1x, 2x, 10x the set's training i_noise
    "kill_levels": (0, 6, 60),        # 0 %, 1 %, 10 % of 600 neurons
    "readout_kill": (0, 6, 60),       # Set A, 5 trials
    "readout_trials": 5,
    "generalisation_trials": 50,
    "group2_test_trials": 5,          # section 3.2.5.2
    "set_b_error_cm": 2.0,            # section 3.3.1.1, Figure 3.19: below 2 cm before 250 ms, every line
    "set_b_rate_hz": 16.0,            # section 3.3.1.1, Figure 3.20: "approximately 16Hz"
    "claims": {
        "best": "among the results, when all the trajectories are analysed together, the smallest NCE average "
                "value comes from the Set B (3.3.1.1, Figure 3.16)",
        "facilitation": "A (10x less noise) and C (10x more) have larger NCE than B: stochastic facilitation "
                        "(3.3.1.1)",
        "error_2cm": "before 250 ms the maximum error is below 2cm for all trajectories (3.3.1.1, Figure 3.19)",
        "rate": "the simulation frequency slows down until it reaches approximately 16Hz (3.3.1.1, Figure 3.20)",
        "stp": "the STP had no effect as the differences in NCE between the sets [C/D, H/I] falls within the "
               "standard error bars (3.3.1.2, Figure 3.21)",
        "graceful": "NCE values increase as the liquid is decimated, but not abruptly (3.3.1.3, Figure 3.22)",
        "delay": "Set E had a worse performance when compared to sets F and G and also when compared to Set B "
                 "(3.3.1.4)",
        "fg": "Sets F and G had a slightly worse NCE when compared to Set B (3.3.1.4)",
        "generalisation": "only the Set G had a significantly worse performance considering all the trajectories "
                          "used during the generalization verification (3.3.1.5, Figure 3.26)",
        "group2_best": "the parameters from the simulation Set K led to the best performance (3.3.2.1, Figure "
                       "3.30)",
        "group2_line2": "the Set J reached error levels much lower than the other configurations for the "
                        "trajectory 2 (3.3.2.1, Figure 3.31)",
        "readout_decimation": "the LSM shows a graceful degradation behaviour for the liquid as well readout "
                              "decimation (3.3.1.3, Figure 3.25)",
    },
}
"""What the thesis says about chapter 3's results (typed from its text; nothing of ours comes from here)."""

BOUNDS = {
    "early_ms": 250.0,
    "rate_window_ms": 100.0,
    "rate_hz": (12.0, 20.0),
    "dip_fraction": 0.5,
    "dip_half_window": 4,
    "graceful_factor": 3.0,
}
"""The bounds of the computed tests (chosen before the runs; README.md gives the reasons). early_ms: Figure
3.19's "before 250 ms". rate_window_ms / rate_hz: the settled rate of Figure 3.20 (the last 100 ms of the
movement) is "approximately 16Hz" when within +-25 %. dip_fraction / dip_half_window: a step is one of Figure
3.20's vertical white lines (a dip of the population rate) when the rate, averaged over the trials, is below
dip_fraction of the median of the dip_half_window steps on either side (chosen after seeing that the dips fall
to 7-14 % of their neighbours, so any fraction from 0.2 to 0.8 finds the same steps in every set; README.md); their
frequency at the end of the movement is judged with rate_hz. graceful_factor: degradation is abrupt when the
cumulative NCE of a damaged or noisier condition exceeds this many times the intact 1x one."""

BACKENDS = ("native", "brian2", "reference")
REFRACTORY = ("brian1.4", "hold")


@dataclass(frozen=True)
class Ch3Config(ChapterConfig):
    """One chapter-3 run; the defaults are the thesis's counts (section 3.2.5) and our stated choices
    (README.md). ``python -m chapters.ch3 --help`` lists the fields with their units and allowed values."""

    sets: tuple = param(tuple(SETS), "parameter sets to train and test (Tables 3.1, 3.2)", choices=tuple(SETS))
    train_trials: int = param(20, "teacher-forced training trials per line", low=1, high=10000)
    test_trials: int = param(50, "closed-loop test trials per line and condition (Group 1)", low=2, high=10000,
                             flag="--trials")
    noise_levels: tuple = param((1.0, 2.0, 10.0), "test i_noise as multiples of the set's training i_noise",
                                kind="tuple")
    kill_levels: tuple = param((0, 6, 60), "killed liquid neurons in the Group-1 tests", kind="tuple")
    readout_kill: tuple = param((0, 6, 60), "zeroed readout weights (Set A; the same neurons in both readouts)",
                                kind="tuple")
    readout_trials: int = param(5, "trials per line and level of the readout decimation", low=0, high=10000)
    generalisation_trials: int = param(50, "trials per generalisation line (8 lines)", low=0, high=10000)
    group2_trials: int = param(5, "test trials per line of Group 2 (sets J-M)", low=2, high=10000)
    refractory: str = param("brian1.4", "the exact semantics' refractoriness: brian1.4 = what Brian 1.4 ran (no "
                            "hold, its float test, one reset value per step); hold = the thesis's text (a one-step "
                            "hold, a reset drawn per spike)", choices=REFRACTORY)
    e_scale: float = param(0.1, "Set E's i_noise / i_offset factor: 0.1 = Set B's (section 3.3.1.4), 1 = Table "
                           "3.1's Default", choices=(0.1, 1.0))
    x_noise: float = param(0.1, "SD of the noise added to the readout's training states (noisy OLS)", low=0.0,
                           high=10.0)
    y_noise: float = param(0.01, "SD of the noise added to the readout's training torques", unit="N m", low=0.0,
                           high=10.0)
    clean_readout: bool = param(True, "also train Set C's readout without the OLS's noise (Figures 3.10, 3.12)")
    fit_trials: int = param(20, "open-loop (teacher-forced) test trials per line of Set C's readout on its training "
                            "inputs (Figure 3.14)", low=0, high=10000)
    rk4_substeps: int = param(2, "RK4 steps per 2 ms step of the arm", low=1, high=64)
    liquid_seed: int = param(93200, "structure seed of the liquid (section 3.2.5)", low=0, high=2 ** 32 - 1)
    backend: str = param("native", "simulator", choices=BACKENDS)
    seed: int = param(0, "root seed of every derived seed", low=0, high=2 ** 32 - 1)

    def check(self) -> None:
        for name, conv in (("noise_levels", float), ("kill_levels", int), ("readout_kill", int)):
            vals = getattr(self, name)
            if any(isinstance(v, str) for v in vals):  # from the command line
                try:
                    object.__setattr__(self, name, tuple(conv(v) for v in vals))
                except ValueError:
                    raise ValueError(f"{name}={list(vals)} must be numbers") from None
        for name, lo, hi, integer in (("noise_levels", 0.0, 1000.0, False), ("kill_levels", 0, 600, True),
                                      ("readout_kill", 0, 600, True)):
            for v in getattr(self, name):
                if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and int(v) != v) \
                        or not lo <= v <= hi:
                    kind = "integers" if integer else "numbers"
                    raise ValueError(f"{name}={list(getattr(self, name))} has {v!r}; allowed {kind} in [{lo}, {hi}]")
        if self.noise_levels[0] != 1.0 or self.kill_levels[0] != 0:
            raise ValueError(f"noise_levels must start with 1 and kill_levels with 0 (the intact 1x tests the "
                             f"rankings are read from), got {list(self.noise_levels)} and {list(self.kill_levels)}")
        rows = self.train_trials * 4 * 251
        if rows < 601:
            raise ValueError(f"train_trials={self.train_trials} gives {rows} training rows: the least squares needs "
                             "at least 601 (600 states and the intercept)")


THESIS = Ch3Config()
HOLD = Ch3Config(refractory="hold", sets=GROUP1, noise_levels=(1.0,), kill_levels=(0,), readout_trials=0,
                 generalisation_trials=0, fit_trials=0)
"""The thesis's text (Table 2.1's 3 / 2 ms as a one-step hold, a reset drawn per spike) for the key rows: Group 1
at 1x, intact (firing rates, Set B's NCE, the set ranking)."""
DEMO = Ch3Config(sets=("A", "B", "C", "D"), test_trials=4, noise_levels=(1.0, 10.0), kill_levels=(0, 60),
                 readout_trials=2, generalisation_trials=0, group2_trials=2, fit_trials=4)
BRIAN2 = Ch3Config(backend="brian2", sets=("B", "D"), train_trials=3, test_trials=4, noise_levels=(1.0,),
                   kill_levels=(0,), readout_kill=(0,), readout_trials=0, generalisation_trials=0, group2_trials=2,
                   fit_trials=0)
"""Brian2 at reduced counts (sets B and D: STP on and off)."""
