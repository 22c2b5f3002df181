"""Chapter 5 configuration: the thesis's numbers (thesis section 5.2; FACTS sections 1, 3, 4, 6).

``THESIS_RESULTS`` are the values the thesis reports, typed from its text so the report can put
ours beside them; nothing of ours is ever taken from here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from lsmarm.tasks import SHAPES

LIQUID_SEEDS = {
    "square": [[8504, 6373, 6528, 9820, 4728], [6878, 1704, 9127, 4863, 8948], [214, 9852, 3943, 8654, 8283],
               [4730, 341, 4093, 7541, 811], [3202, 913, 4191, 4309, 9239]],
    "triangle": [[1604, 4865, 5606, 394, 3298], [7526, 7407, 4280, 6879, 2611], [1279, 9653, 5715, 3570, 4335],
                 [6101, 8256, 9372, 2739, 1444], [3496, 5715, 5436, 4689, 7052]],
    "circle": [[6232, 8718, 814, 1159, 1765], [29, 236, 3704, 5331, 3596], [2635, 6893, 6930, 844, 627],
               [4693, 214, 132, 3070, 1139], [6384, 2478, 89, 8327, 5817]],
}
"""The author's liquid seeds [R0..R4] per shape (FACTS section 1); R1-R3 define each liquid."""

SERIAL_LIQUID = [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
"""Serial trial k uses copies of liquid SERIAL_LIQUID[k % 10] (FACTS section 3)."""

THESIS_RESULTS = {
    # normalised DTW means (thesis Figures 5.19-5.21)
    "dtw_norm": {"square": {"parallel": 0.20, "serial": 0.56}, "circle": {"parallel": 0.08, "serial": 0.50},
                 "triangle": {"parallel": 0.05, "serial": 0.58}},
    # raw DTW means in metres (the author's stored results; FACTS section 6)
    "dtw_raw": {"square": {"parallel": 29.35, "serial": 82.92}, "triangle": {"parallel": 8.53, "serial": 95.52},
                "circle": {"parallel": 10.33, "serial": 65.93}},
    # Z max-delta in mm (thesis section 5.3.4)
    "z_max_delta_mm": {"square": {"parallel": 1.12, "serial": 7.92}, "circle": {"parallel": 2.10, "serial": 5.09},
                       "triangle": {"parallel": 0.71, "serial": 6.35}},
    # Z original in mm (thesis Figures 5.22-5.27)
    "z_original_mm": {"square": 739.93, "circle": 739.62, "triangle": 739.93},
}

AUTHOR_READOUTS_REIMPLEMENTATION = {
    # raw DTW means (m) an independent re-implementation measured with the author's readouts
    # (../shared/author-data/README.md), 10 trials each
    "square": {"parallel": 21.6, "serial": 67.2}, "triangle": {"parallel": 17.5, "serial": 106.9},
    "circle": {"parallel": 5.5, "serial": 78.7},
}

BACKENDS = ("native", "brian2", "spinnaker")
LIQUIDS = ("thesis", "random")
READOUTS = ("ours", "author")
IK_ORIENTATIONS = ("start", "vertical")
TEACHERS = ("ik", "vrep")


@dataclass(frozen=True)
class Ch5Config:
    """One chapter-5 run. Defaults are the thesis's counts.

    shapes: which shapes. train_trials: teacher-forced trials per liquid. test_trials: parallel and
    serial trials per shape. steps: closed-loop steps per test trial. train_steps: teacher samples
    used for training (1000). noise_sigma: noise current SD (nA). alpha: ridge penalty. backend,
    liquids (``thesis`` seeds or ``random``), readouts (``ours`` trained here or the ``author``'s),
    n_liquids: liquids per ensemble. seed: root seed of every derived seed. ik: the teacher's pen
    orientation -- ``start`` holds the start pose's (as the author's V-REP trajectories do, ~2 degrees
    from vertical), ``vertical`` keeps the pen exactly vertical. teacher: ``ik`` (our Baxter IK of the
    shape, the default) or ``vrep`` (the author's recorded V-REP joints, from the author's data: tells
    robot/IK effects apart from network effects).
    """

    shapes: tuple = SHAPES
    train_trials: int = 100
    test_trials: int = 10
    steps: int = 2000
    train_steps: int = 1000
    noise_sigma: float = 1.0
    alpha: float = 1.0
    backend: str = "native"
    liquids: str = "thesis"
    readouts: str = "ours"
    n_liquids: int = 5
    seed: int = 0
    ik: str = "start"
    teacher: str = "ik"

    def __post_init__(self) -> None:
        shapes = tuple(self.shapes)
        bad = [s for s in shapes if s not in SHAPES]
        if not shapes or bad:
            raise ValueError(f"shapes={list(shapes)} has unknown shapes {bad}; allowed {list(SHAPES)}")
        object.__setattr__(self, "shapes", shapes)
        for name, lo, hi in (("train_trials", 1, 10000), ("test_trials", 2, 10000), ("steps", 1, 100000),
                             ("train_steps", 10, 1000), ("n_liquids", 1, 5)):
            v = getattr(self, name)
            if not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"{name}={v!r} is out of range; allowed integers in [{lo}, {hi}]")
        if not 0 <= self.noise_sigma <= 100:
            raise ValueError(f"noise_sigma={self.noise_sigma} is out of range; allowed [0, 100] nA")
        if not self.alpha >= 0:
            raise ValueError(f"alpha={self.alpha} is out of range; allowed [0, inf)")
        for name, allowed in (("backend", BACKENDS), ("liquids", LIQUIDS), ("readouts", READOUTS),
                              ("ik", IK_ORIENTATIONS), ("teacher", TEACHERS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name}={getattr(self, name)!r} is not allowed; choose one of {allowed}")
        if self.readouts == "author" and (self.liquids != "thesis" or self.n_liquids != 5):
            raise ValueError("readouts='author' needs liquids='thesis' and n_liquids=5 (the author's liquids)")

    def to_dict(self) -> dict:
        """JSON-ready configuration (what the result store's manifest records)."""
        d = dataclasses.asdict(self)
        d["shapes"] = list(self.shapes)
        return d

    def replace(self, **changes) -> "Ch5Config":
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)


THESIS = Ch5Config()
DEMO = Ch5Config(shapes=("square",), train_trials=20, test_trials=5)
