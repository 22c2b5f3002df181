"""Chapter 5 configuration: the thesis's numbers (thesis section 5.2) and the author's IJCNN2016 code
and data where the text leaves them out (methods: chapters/ch5/README.md).

``THESIS_RESULTS`` are the values the thesis reports, typed from its text so the report can put
ours beside them; nothing of ours is ever taken from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from lsmarm.experiment import ChapterConfig, param
from lsmarm.tasks import SHAPES

LIQUID_SEEDS = {
    "square": [[8504, 6373, 6528, 9820, 4728], [6878, 1704, 9127, 4863, 8948], [214, 9852, 3943, 8654, 8283],
               [4730, 341, 4093, 7541, 811], [3202, 913, 4191, 4309, 9239]],
    "triangle": [[1604, 4865, 5606, 394, 3298], [7526, 7407, 4280, 6879, 2611], [1279, 9653, 5715, 3570, 4335],
                 [6101, 8256, 9372, 2739, 1444], [3496, 5715, 5436, 4689, 7052]],
    "circle": [[6232, 8718, 814, 1159, 1765], [29, 236, 3704, 5331, 3596], [2635, 6893, 6930, 844, 627],
               [4693, 214, 132, 3070, 1139], [6384, 2478, 89, 8327, 5817]],
}
"""The author's liquid seeds [R0..R4] per shape (IJCNN2016 BaxterArm_VREP_simulation_data/{shape}/
liqseeds.gzpickle); R1-R3 define each liquid."""

SERIAL_LIQUID = [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
"""Serial trial k uses copies of liquid SERIAL_LIQUID[k % 10] (thesis section 5.2.7: each liquid twice; the
order of the author's IJCNN2016 BEE_Simulator_ArmControl_VREP_LSM_DATA-TESTER.ipynb, "true_serial")."""

THESIS_RESULTS = {
    # normalised DTW means (thesis Figures 5.19-5.21)
    "dtw_norm": {"square": {"parallel": 0.20, "serial": 0.56}, "circle": {"parallel": 0.08, "serial": 0.50},
                 "triangle": {"parallel": 0.05, "serial": 0.58}},
    # raw DTW means in metres (the author's stored V-REP results, IJCNN2016
    # BaxterArm_VREP_simulation_data/{shape}/baxter_xyz_dtw_{parallel,true_serial}.pickle; the circle's
    # serial mean is 65.9248)
    "dtw_raw": {"square": {"parallel": 29.35, "serial": 82.92}, "triangle": {"parallel": 8.53, "serial": 95.52},
                "circle": {"parallel": 10.33, "serial": 65.92}},
    # Z max-delta in mm (thesis section 5.3.4); the circle's parallel value contradicts the caption of
    # Figure 5.24 (Z original 739.62, max 739.99, min 739.07 mm: a max-delta of 0.55 mm)
    "z_max_delta_mm": {"square": {"parallel": 1.12, "serial": 7.92},
                       "circle": {"parallel": {"text (section 5.3.4)": 2.10, "Figure 5.24 caption": 0.55},
                                  "serial": 5.09},
                       "triangle": {"parallel": 0.71, "serial": 6.35}},
    # Z original, maximum and minimum in mm (captions of thesis Figures 5.22-5.27)
    "z_original_mm": {"square": 739.93, "circle": 739.62, "triangle": 739.93},
    "z_max_mm": {"square": {"parallel": 740.74, "serial": 740.64}, "circle": {"parallel": 739.99, "serial": 741.44},
                 "triangle": {"parallel": 740.49, "serial": 740.25}},
    "z_min_mm": {"square": {"parallel": 738.81, "serial": 732.01}, "circle": {"parallel": 739.07, "serial": 734.53},
                 "triangle": {"parallel": 739.22, "serial": 733.58}},
    "z_figure": {("square", "parallel"): "5.22", ("square", "serial"): "5.23", ("circle", "parallel"): "5.24",
                 ("circle", "serial"): "5.25", ("triangle", "parallel"): "5.26", ("triangle", "serial"): "5.27"},
}
"""The numbers the thesis reports (typed from its text; nothing of ours is ever taken from here)."""

GOOD_DTW_M = {"square": 40.0, "triangle": 20.0, "circle": 20.0}
"""A trial is *good* (it draws the shape) when its raw DTW is under its shape's threshold (m). Each sits
between the author's good V-REP trials and his stuck ones (IJCNN2016 BaxterArm_VREP_simulation_data/
{shape}/tests/baxter_xyz_dtw_parallel.pickle): square good 18-31 m (the hold after the drawing adds
about 25 m), stuck 51 m; triangle good 5-14 m; circle good 3-4 m, stuck 29 and 49 m. Our trials are
bimodal the same way (run-away trials cost 50 m or more)."""
STUCK_DTW_M = 50.0
"""A parallel trial is *stuck* (thesis section 5.3.2: it "got stuck in a constant value") when its raw
DTW is 50 m or more."""
COVERAGE_MM = 20.0
"""A point of the shape is *reached* when the pen passes within 20 mm of it (the coverage of a trial is
the fraction of the shape's points it reaches)."""

AUTHOR_READOUTS_REIMPLEMENTATION = {
    # raw DTW means (m) an independent re-implementation of the author's pipeline (Bee step order,
    # the author's IJCNN2016 readouts, tip by forward kinematics instead of V-REP) measured, 10 trials each
    "square": {"parallel": 21.6, "serial": 67.2}, "triangle": {"parallel": 17.5, "serial": 106.9},
    "circle": {"parallel": 5.5, "serial": 78.7},
}

BACKENDS = ("native", "brian2", "spinnaker")
LIQUIDS = ("thesis", "random")
READOUTS = ("ours", "author")
IK_ORIENTATIONS = ("start", "vertical")
TEACHERS = ("ik", "vrep")


@dataclass(frozen=True)
class Ch5Config(ChapterConfig):
    """One chapter-5 run; the defaults are the thesis's counts (section 5.2). ``python -m chapters.ch5
    --help`` lists the fields with their units and allowed values."""

    shapes: tuple = param(SHAPES, "shapes to draw", choices=SHAPES)
    train_trials: int = param(100, "teacher-forced training trials per liquid", low=1, high=10000)
    test_trials: int = param(10, "parallel and serial closed-loop test trials per shape (the thesis-sized "
                             "sample the figures show)", low=2, high=10000, flag="--trials")
    large_trials: int = param(100, "trials per shape and mode of the large run the verdicts resample (its "
                              "first test_trials are the thesis-sized sample; 0 = none)", low=0, high=100000)
    steps: int = param(2000, "closed-loop steps per test trial (2 ms each)", low=1, high=100000)
    train_steps: int = param(1000, "teacher samples used for training", low=10, high=1000)
    noise_sigma: float = param(1.0, "noise current sigma", unit="nA", low=0.0, high=100.0, flag="--noise")
    alpha: float = param(1.0, "ridge penalty of the readouts", low=0.0, high=1e12)
    backend: str = param("native", "simulator", choices=BACKENDS)
    liquids: str = param("thesis", "the author's liquid seeds (thesis) or fresh random liquids", choices=LIQUIDS)
    readouts: str = param("ours", "train our readouts, or run the author's stored readouts on our liquids",
                          choices=READOUTS)
    n_liquids: int = param(5, "liquids per ensemble", low=1, high=5)
    seed: int = param(0, "root seed of every derived seed", low=0, high=2 ** 32 - 1)
    ik: str = param("start", "teacher pen orientation: the start pose's (as the author's V-REP "
                    "trajectories, ~2 degrees from vertical) or exactly vertical", choices=IK_ORIENTATIONS)
    teacher: str = param("ik", "train on our Baxter IK joints or the author's V-REP joints (author data)",
                         choices=TEACHERS)

    def check(self) -> None:
        if 0 < self.large_trials < 2 * self.test_trials:
            raise ValueError(f"large_trials={self.large_trials} must be 0 or at least twice test_trials="
                             f"{self.test_trials} (the verdicts draw test_trials-sized samples from it)")
        if self.readouts == "author" and (self.liquids != "thesis" or self.n_liquids != 5):
            raise ValueError("readouts='author' needs liquids='thesis' and n_liquids=5 (the author's liquids)")


THESIS = Ch5Config()
DEMO = Ch5Config(shapes=("square",), train_trials=20, test_trials=5, large_trials=20)
