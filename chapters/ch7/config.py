"""Chapter 7 configuration: the thesis's numbers (thesis sections 7.2-7.3, Tables 7.1-7.4) and the
author's IJCNN2017-2 code where the text leaves them out (methods: chapters/ch7/README.md).

``THESIS_RESULTS`` are the values the thesis reports, typed from its text so the report can put ours
beside them; nothing of ours is ever taken from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from lsmarm.experiment import INPUT_NOISE, ChapterConfig, param

SYSTEMS = ("modular", "monolithic")
"""Chapter 6's two systems (thesis section 7.2.1: "the same specifications presented in Chapter 6")."""

EXPERIMENTS = ("connections", "neurons", "column", "columns")
"""The four decimations: a percentage of every column's internal connections (section 7.2.2), a number
of neurons in every column (7.2.3), a number of neurons in one random column (7.2.4) and whole columns
(7.2.5)."""

INTACT = "intact"
"""The baseline's tag: no damage (the author's level 0 of the neuron, single-column and column runs;
Figure 7.6 shows it)."""

THESIS_LEVELS = {
    "connections": (1.0, 2.5, 5.0, 7.5, 10.0, 25.0, 50.0, 75.0, 100.0),  # % (section 7.2.2)
    "neurons": (6, 12, 18, 24, 30, 36, 42, 48, 54, 60),  # per column (section 7.2.3)
    "column": (30, 60, 90, 120, 150, 180, 210, 240, 270, 300),  # in one random column (section 7.2.4)
    "columns": (1, 2, 3, 4),  # whole columns (section 7.2.5)
}

TABLE = {"connections": "7.1", "neurons": "7.2", "column": "7.3", "columns": "7.4"}
FIGURE = {"connections": "7.3", "neurons": "7.4", "column": "7.5", "columns": "7.7"}
UNIT = {"connections": "% of each column's connections", "neurons": "neurons per column",
        "column": "neurons in one random column", "columns": "whole columns"}

THESIS_RESULTS = {
    # (t, p) of ttest_ind(Monolithic, Modular, equal_var=False) per level, typed from Tables 7.1-7.4
    # (t > 0: Monolithic's mean DTW is higher, i.e. Modular better); a p printed as 0.0000 is below 5e-5
    "tables": {
        "connections": {1.0: (1.9750, 0.0497), 2.5: (2.8941, 0.0042), 5.0: (-0.1803, 0.8571), 7.5: (0.2695, 0.7878),
                        10.0: (0.4656, 0.6421), 25.0: (-2.5206, 0.0125), 50.0: (-0.4167, 0.6775),
                        75.0: (-2.0999, 0.0370), 100.0: (-7.5188, 0.0000)},
        "neurons": {6: (2.9848, 0.0032), 12: (3.5899, 0.0004), 18: (0.5569, 0.5782), 24: (0.0574, 0.9543),
                    30: (1.5051, 0.1339), 36: (0.3256, 0.7451), 42: (1.9258, 0.0556), 48: (-1.9451, 0.0532),
                    54: (0.3843, 0.7012), 60: (0.2321, 0.8167)},
        "column": {30: (2.1544, 0.0324), 60: (2.3023, 0.0224), 90: (3.3502, 0.0010), 120: (2.9712, 0.0034),
                   150: (2.6311, 0.0092), 180: (1.7074, 0.0894), 210: (1.2765, 0.2033), 240: (2.5349, 0.0120),
                   270: (0.5581, 0.5774), 300: (3.2891, 0.0012)},
        "columns": {1: (38.7050, 0.0000), 2: (28.3430, 0.0000), 3: (29.9274, 0.0000), 4: (21.9195, 0.0000)},
    },
    # Table 7.3 at full precision, as the author's IJCNN2017-2 DWT-TESTER.ipynb cell 14 prints it (the
    # same numbers: a check that the tables are ttest_ind(Monolithic, Modular))
    "table_7_3_notebook": {30: (2.15441217534, 0.0324252255594), 60: (2.3022959059, 0.0223585017217),
                           90: (3.3501520559, 0.000973301031869), 120: (2.97117844123, 0.00335078134119),
                           150: (2.63113231739, 0.00919722993343), 180: (1.70739838185, 0.0894188029611),
                           210: (1.27651491765, 0.203284051204), 240: (2.5348546192, 0.0120269794904),
                           270: (0.558115121917, 0.577397013277), 300: (3.28909275391, 0.00120565800268)},
    # Figure 7.5's means (m) per level, read off the author's plot of them (IJCNN2017-2 DWT-TESTER.ipynb, the
    # output of cell 13, which saves the figure): the markers' centres to about +-0.5 m. The only chapter-7 DTW
    # values the author's repository shows; the other figures' plots are not in it
    "figure_7_5": {
        "modular": {30: 80.1, 60: 93.8, 90: 98.6, 120: 104.1, 150: 111.9, 180: 114.6, 210: 121.6, 240: 121.9,
                    270: 123.1, 300: 124.3},
        "monolithic": {30: 95.5, 60: 109.0, 90: 118.3, 120: 120.8, 150: 125.1, 180: 122.2, 210: 126.5, 240: 130.8,
                       270: 125.1, 300: 132.9},
    },
    "p_printed_zero_below": 5e-5,
    "trials_per_level": 100,
    "runs": 6600,  # section 7.3: "six thousand and six hundred unique trials" (2 x 100 x 33 levels)
    "neurons_per_column": 600,
}
"""The numbers the thesis reports (typed from its text; nothing of ours is ever taken from here)."""

AUTHOR_START = (-0.5988172292709351, -0.6402817368507385, 2.042017936706543, 0.20936454832553864)
"""The start joints (rad) of the author's chapter-7 runs: row 0 of IJCNN2017-2's
simulation_data_00003/experiment_0001/XY_movement_square.npy (float32 values; the DATA-TESTER notebooks'
cell 13 prints them). ICONIP2016's copy of that file, chapter 6's teacher, differs by up to 8e-5 rad (another
V-REP recording) and by 1.2e-7 rad in S1 at row 0, enough to move S1's first input to the next input
neuron (the start sits on a tie of the input grid). Used with ``--readouts author``."""

FAIL_DTW_M = 50.0
"""A trial *fails* (it does not draw the square) when its raw DTW is 50 m or more: chapter 6's stuck
threshold (Figure 6.5a's trials cost 5-35 m or 70-140 m, nothing between)."""

FIGURE_7_6_LIMITS_M = (-0.05, 0.2)
"""Figure 7.6's axes: x and y from -0.05 to 0.2 m, the path relative to its start (the author's
IJCNN2017-2 DATA-TESTER-FK.ipynb cell 8)."""

BACKENDS = ("native", "brian2", "spinnaker")
READOUTS = ("ours", "author")
IK_ORIENTATIONS = ("start", "vertical")
TEACHERS = ("ik", "vrep")
CONNECTION_RULES = ("truncate", "round")
ERROR_BARS = ("sem", "author")
FIGURE_ONLY = ("error_bars",)
"""Fields that change only the figures: left out of the result folder's name and configuration."""

_LIMITS = {"connections": (0.0, 100.0), "neurons": (1, 600), "column": (1, 600), "columns": (1, 4)}


def _levels(name: str, values, kind) -> tuple:
    lo, hi = _LIMITS[name]
    out = []
    for v in values:
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"{name}_levels={list(values)} must be numbers; {v!r} is not") from None
        if kind is int:
            if not x.is_integer():
                raise ValueError(f"{name}_levels={list(values)} must be whole numbers; {v!r} is not")
            x = int(x)
        if not (lo < x <= hi if name == "connections" else lo <= x <= hi):
            side = "(" if name == "connections" else "["
            raise ValueError(f"{name}_levels={list(values)} has {v!r} out of range; allowed {side}{lo:g}, {hi:g}]")
        out.append(x)
    if len(set(out)) != len(out):
        raise ValueError(f"{name}_levels={list(values)} repeats a level")
    return tuple(sorted(out))


@dataclass(frozen=True)
class Ch7Config(ChapterConfig):
    """One chapter-7 run; the defaults are the thesis's counts (sections 7.2-7.3). ``python -m chapters.ch7
    --help`` lists the fields with their units and allowed values."""

    systems: tuple = param(SYSTEMS, "systems to test", choices=SYSTEMS)
    experiments: tuple = param(EXPERIMENTS, "decimation experiments to run", choices=EXPERIMENTS)
    connections_levels: tuple = param(THESIS_LEVELS["connections"], "connections removed from each column's "
                                      "excitatory-pre and inhibitory-pre synapse lists, each in (0, 100]",
                                      kind="tuple", unit="percent")
    neurons_levels: tuple = param(THESIS_LEVELS["neurons"], "neurons killed in every column, each in [1, 600]",
                                  kind="tuple", unit="neurons")
    column_levels: tuple = param(THESIS_LEVELS["column"], "neurons killed in one random column, each in [1, 600]",
                                 kind="tuple", unit="neurons")
    columns_levels: tuple = param(THESIS_LEVELS["columns"], "whole columns disconnected, each in [1, 4]",
                                  kind="tuple", unit="columns")
    baseline: bool = param(True, "also run the intact systems (level 0 of the neuron, single-column and column "
                           "experiments)")
    test_trials: int = param(100, "closed-loop test trials per level and system (the thesis's count)", low=2,
                             high=10000, flag="--trials")
    connection_rule: str = param("truncate", "how many synapses a percentage removes: int(n x fraction), the "
                                 "author's, or round(n x fraction), the library's drop_synapses",
                                 choices=CONNECTION_RULES)
    noise_level: float = param(1.0, "noise level A_noise of the tests (test sigma = A_noise x noise)", low=0.0,
                               high=100.0)
    steps: int = param(2000, "closed-loop steps per test trial (2 ms each)", low=1, high=100000)
    backend: str = param("native", "simulator of the tests (the readouts are chapter 6's, trained on native)",
                         choices=BACKENDS)
    readouts: str = param("ours", "chapter 6's readouts (ours, from its result store or trained as it trains "
                          "them), or the author's stored ICONIP2016 readouts", choices=READOUTS)
    train_trials: int = param(100, "teacher-forced training trials per readout (chapter 6's)", low=1, high=10000)
    train_steps: int = param(1000, "teacher samples used for training (chapter 6's)", low=10, high=1000)
    noise_sigma: float = param(1.0, "noise current sigma of training, and the unit of A_noise", unit="nA", low=0.0,
                               high=100.0, flag="--noise")
    alpha: float = param(1.0, "ridge penalty of the readouts (chapter 6's)", low=0.0, high=1e12)
    ik: str = param("start", "teacher pen orientation of chapter 6's training", choices=IK_ORIENTATIONS)
    teacher: str = param("ik", "chapter 6's teacher: our Baxter IK joints or the author's V-REP joints (author "
                         "data)", choices=TEACHERS)
    train_input: str = param("shared", "chapter 6's Monolithic training input noise: shared by the five liquids "
                             "of a trial, or drawn per liquid", choices=INPUT_NOISE)
    seed: int = param(0, "root seed of every derived seed (chapter 6's training uses the same root)", low=0,
                      high=2 ** 32 - 1)
    error_bars: str = param("sem", "figure error bars: the standard error over the trials of a level, or the "
                            "author's std (ddof 0) / sqrt(number of levels)", choices=ERROR_BARS)

    def check(self) -> None:
        for name in EXPERIMENTS:
            field = f"{name}_levels"
            object.__setattr__(self, field, _levels(name, getattr(self, field), float if name == "connections"
                                                    else int))

    def levels(self, experiment: str) -> tuple:
        """The damage levels of ``experiment`` (% of connections, neurons or columns)."""
        return getattr(self, f"{experiment}_levels")

    @property
    def n_levels(self) -> int:
        """Damaged levels per system over the experiments that run."""
        return sum(len(self.levels(e)) for e in self.experiments)

    def results_dict(self) -> dict:
        """The configuration the result store records (the figure-only fields left out)."""
        return {k: v for k, v in self.to_dict().items() if k not in FIGURE_ONLY}


THESIS = Ch7Config()
DEMO = Ch7Config(train_trials=20, test_trials=20)
