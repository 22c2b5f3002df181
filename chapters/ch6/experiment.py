"""Chapter 6 experiment: Modular and Monolithic ensembles of the five chapter-5 square liquids under
noise (thesis sections 6.2-6.3).

Written on :mod:`lsmarm.experiment`:

- training conditions (one trial each): ``train-square-modular-L<k>`` (k = 0..4), ``train_trials``
  teacher-forced trials of liquid k and Ridge(alpha) on its 600 filtered states; and
  ``train-square-monolithic``, ``train_trials`` teacher-forced trials of all five liquids at once (the
  same input for all five, one network seed each) and one Ridge(alpha) on their 3000 filtered states
  concatenated in liquid order. Both accumulate X'X (:class:`~lsmarm.readout.RidgeAccumulator`), never
  the 99,900 rows.
- test conditions ``square-<system>-<A_noise>`` (``test_trials`` each; ``large_trials`` at the lowest
  level): closed-loop trials of ``steps`` steps from the first teacher sample with the noise current's
  sigma ``A_noise x noise_sigma`` in every liquid. A trial stores its pen tip (forward kinematics), its
  raw DTW against the square and, for its first :data:`~chapters.ch6.config.FIGURE_TRIALS` trials, the
  commanded joints.

:func:`analyse` turns the stored trials into the chapter's per-level costs, stuck trials, Z and shapes.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lsmarm.backends import ClosedLoopTask
from lsmarm.encoding import baxter_code, baxter_index_noise, normalisation, normalise
from lsmarm.experiment import Condition, Ensemble, Experiment, Readout, RunResult, TeacherForcing
from lsmarm.liquid import bee_liquid
from lsmarm.metrics import dtw
from lsmarm.readout import RidgeAccumulator, baxter_training_rows
from lsmarm.tasks import shape_path

from chapters.ch5.config import LIQUID_SEEDS
from chapters.ch5.experiment import teacher_joints

from .config import FIGURE_TRIALS, RECTANGLE, STUCK_DTW_M, Ch6Config

SHAPE = "square"
N_LIQUIDS = 5


# --------------------------------------------------------------------------------------------------
# preparation


@dataclass
class SquareSetup:
    """What every trial reads: teacher joints (T, 4) rad, the normalisation's bias and span (4,) rad,
    the square's XY reference (1000, 2) m, the five liquids, the pen tip at the start pose (3,) m, and
    (for the author's readouts) their stored weights."""

    teacher: np.ndarray
    bias: np.ndarray
    span: np.ndarray
    reference: np.ndarray
    specs: list
    start_tip: np.ndarray
    author_readouts: dict | None = None


def prepare(config: Ch6Config, author_data: str | Path | None = None) -> SquareSetup:
    """Teacher, normalisation and liquids of the square (chapter 5's), or the author's for his readouts."""
    from lsmarm.robots.baxter import pen_tip

    author = None
    if config.readouts == "author":
        from lsmarm.thesis_data import load_iconip, load_shape

        author = load_iconip(author_data)
        art = load_shape(SHAPE, author_data)  # the ICONIP2016 readouts use the chapter-5 square's bias and range
        teacher = author["joints"][: config.train_steps]
        bias, span = art.bias, art.range_
        seeds = [s[:5] for s in author["seeds"]]
    else:
        if config.teacher == "vrep":
            from lsmarm.thesis_data import load_shape

            teacher = load_shape(SHAPE, author_data).joints[: config.train_steps]
        else:
            teacher = teacher_joints(SHAPE, config.train_steps, config.ik)
        bias, span = normalisation(teacher)
        seeds = LIQUID_SEEDS[SHAPE]
    specs = [bee_liquid(s) for s in seeds[:N_LIQUIDS]]
    teacher = np.asarray(teacher, dtype=np.float64)
    return SquareSetup(teacher, np.asarray(bias, dtype=np.float64), np.asarray(span, dtype=np.float64),
                       shape_path(SHAPE), specs, np.asarray(pen_tip(teacher[0]), dtype=np.float64), author)


def train_condition(system: str, liquid: int | None = None) -> Condition:
    """The training condition of one readout: ``train-square-modular-L<k>`` or ``train-square-monolithic``."""
    return Condition("train", shape=SHAPE, mode=system, liquid=liquid)


class Ch6Experiment(Experiment):
    """Chapter 6 on the experiment layer (see the module docstring)."""

    prefix = "ch6"
    seed_key = "ch6"
    desc = "ch6"
    test_batch_size = 10  # a 2000-step trial takes about 20 ms: ten per stored batch keep the store's cost small

    def prepare(self) -> None:
        self.setup = prepare(self.config, self.author_data)
        self.code = baxter_code()

    def store_name(self) -> str:
        return experiment_name(self.config)

    # ----- training
    def training_conditions(self) -> list[Condition]:
        out = []
        if "modular" in self.config.systems:
            out += [train_condition("modular", k) for k in range(N_LIQUIDS)]
        if "monolithic" in self.config.systems:
            out.append(train_condition("monolithic"))
        return out

    def training(self, condition: Condition) -> TeacherForcing:
        cfg = self.config
        s = self.setup
        clean = self.code.indices(normalise(s.teacher, s.bias, s.span))
        specs = s.specs if condition.mode == "monolithic" else [s.specs[condition.liquid]]
        return TeacherForcing(
            specs=specs, code=self.code, trials=cfg.train_trials,
            inputs=functools.partial(baxter_index_noise, clean, self.code),
            rows=functools.partial(baxter_training_rows, theta=s.teacher, bias=s.bias, range_=s.span,
                                   overwrite=True),
            estimator=functools.partial(RidgeAccumulator, cfg.alpha), noise_sigma=cfg.noise_sigma,
            backend=cfg.backend, input_noise=cfg.train_input)

    def given_readouts(self) -> dict:
        if self.config.readouts != "author":
            return {}
        a = self.setup.author_readouts
        out = {}
        for c in self.training_conditions():
            out[c] = Readout(*(a["monolithic"] if c.mode == "monolithic" else a["modular"][c.liquid]))
        return out

    # ----- tests
    def test_conditions(self) -> list[Condition]:
        return [Condition(shape=SHAPE, mode=m, level=a) for m in self.config.systems for a in self.config.levels]

    def test_trials(self, condition: Condition) -> int:
        return test_trials(self.config, condition.level)

    def ensemble(self, condition: Condition, trial: int, seed: int) -> Ensemble:
        cfg = self.config
        s = self.setup
        if condition.mode == "monolithic":
            readouts = [self.readouts[train_condition("monolithic")].pair()]
        else:
            readouts = [self.readouts[train_condition("modular", k)].pair() for k in range(N_LIQUIDS)]
        task = ClosedLoopTask(code=self.code, readouts=readouts, bias=s.bias, range_=s.span, start=s.teacher[0],
                              steps=cfg.steps, mode=condition.mode)
        return Ensemble(list(s.specs), task, noise_sigma=condition.level * cfg.noise_sigma, backend=cfg.backend)

    def record(self, condition: Condition, trial: int, result) -> dict:
        """The pen tip (FK), the raw DTW against the square with the tip translated so its start is the
        square's first point, and the commands of the first FIGURE_TRIALS trials."""
        from lsmarm.robots.baxter import pen_tip

        tip = np.asarray(pen_tip(result.command), dtype=np.float64)
        ref = self.setup.reference
        rec = {"tip": tip, "dtw": np.float64(dtw(ref, tip[:, :2] + (ref[0] - tip[0, :2])))}
        if trial < FIGURE_TRIALS:
            rec["command"] = result.command
        return rec


def run(config: Ch6Config, out: str | Path = "results", workers: int | None = None, progress: bool = True,
        author_data: str | Path | None = None) -> RunResult:
    """Run (or resume) the chapter."""
    return Ch6Experiment(config, author_data).run(out, workers, progress)


def experiment_name(config: Ch6Config) -> str:
    """The result folder's name of a configuration (readable parts plus a hash of the whole)."""
    return config.folder_name(f"ch6-{'-'.join(config.systems)}-{config.backend}-{config.readouts}")


def test_trials(config: Ch6Config, level: float) -> int:
    """Trials of one level: the large run at the lowest level (its first ``test_trials`` are the
    thesis-sized sample), ``test_trials`` elsewhere."""
    if config.large_trials and level == config.levels[0]:
        return max(config.test_trials, config.large_trials)
    return config.test_trials


# --------------------------------------------------------------------------------------------------
# analysis


def turn_deg(xy: np.ndarray) -> float:
    """How far (degrees) the path turns around the centre of its own bounding box: the largest
    |angle - start angle| of the unwrapped polar angle."""
    c = (xy.min(0) + xy.max(0)) / 2.0
    ang = np.unwrap(np.arctan2(xy[:, 1] - c[1], xy[:, 0] - c[0]))
    return float(np.degrees(np.abs(ang - ang[0]).max()))


def box_coverage(xy: np.ndarray, tolerance: float = RECTANGLE["tolerance"], per_side: int = 40) -> float:
    """The fraction of ``4 per_side`` points spread evenly along the four sides of the path's bounding box
    that the path passes within ``tolerance`` x the box's shorter side of (1 for a path on its box, 0.68
    for a circle)."""
    from scipy.spatial import cKDTree

    lo, hi = xy.min(0), xy.max(0)
    u = np.linspace(0.0, 1.0, per_side, endpoint=False)
    w, h = hi - lo
    pts = np.concatenate([np.c_[lo[0] + u * w, np.full(per_side, lo[1])], np.c_[np.full(per_side, hi[0]), lo[1] + u * h],
                          np.c_[hi[0] - u * w, np.full(per_side, hi[1])], np.c_[np.full(per_side, lo[0]), hi[1] - u * h]])
    d, _ = cKDTree(xy).query(pts)
    return float(np.mean(d <= tolerance * min(w, h)))


def draws_rectangle(xy: np.ndarray, side: float) -> bool:
    """Whether a pen path (n, 2) m draws a rectangle (:data:`~chapters.ch6.config.RECTANGLE`): both sides
    of its bounding box are at least ``side_fraction`` of the square's ``side``, it turns at least
    ``turn_deg`` degrees around the box's centre and it runs along the box's sides
    (:func:`box_coverage` at least ``coverage``)."""
    box = xy.max(0) - xy.min(0)
    return bool(box.min() >= RECTANGLE["side_fraction"] * side and turn_deg(xy) >= RECTANGLE["turn_deg"]
                and box_coverage(xy) >= RECTANGLE["coverage"])


@dataclass
class Level:
    """One system at one noise level, over every stored trial (``N``; the first ``n`` are the
    thesis-sized sample): tips (N, steps + 1, 3) m translated so trial 0 starts at the square's first
    point (z relative to trial 0's start), raw DTW (N,) m, Z max-delta (N,) mm, the pen's largest XY
    distance from its start (N,) mm, and which trials draw a rectangle / are stuck."""

    system: str
    level: float
    n: int
    tips: np.ndarray
    dtw: np.ndarray
    z_max_delta_mm: np.ndarray
    xy_reach_mm: np.ndarray
    rectangle: np.ndarray
    commands: dict

    @property
    def N(self) -> int:
        return int(self.dtw.size)

    @property
    def sample(self) -> np.ndarray:
        """The thesis-sized sample's raw DTW (n,)."""
        return self.dtw[: self.n]

    @property
    def stuck(self) -> np.ndarray:
        return self.dtw >= STUCK_DTW_M

    def summary(self) -> dict:
        """Mean, standard error (ddof 1), median of the thesis-sized sample."""
        x = self.sample
        return {"mean": float(x.mean()), "sem": float(x.std(ddof=1) / np.sqrt(x.size)), "median": float(np.median(x))}


def analyse(result: RunResult) -> dict:
    """Per system and level: :class:`Level` (costs, Z, shapes) of every stored trial.

    Returns {"levels", "n", "systems", "side" (m), "by": {(system, level): Level}}. All trials of one
    level are translated by one offset (that level's trial 0's start); every trial starts from the same
    joints, so this is each trial's own start and the DTW the trial stored was computed with it --
    checked here."""
    cfg = result.config
    setup = result.experiment.setup
    ref = setup.reference
    side = float(np.ptp(ref[:, 0]))
    by = {}
    for system in cfg.systems:
        for level in cfg.levels:
            recs = result.test(shape=SHAPE, mode=system, level=level)
            tips = np.stack([r["tip"] for r in recs.values()])
            if not np.array_equal(tips[:, 0], np.broadcast_to(tips[0, 0], tips[:, 0].shape)):
                raise ValueError(f"{system} at A_noise {level:g}: the trials do not all start at trial 0's tip")
            start = tips[0, 0].copy()
            offset = np.array([ref[0, 0] - start[0], ref[0, 1] - start[1], -start[2]])
            moved = tips + offset
            xy = moved[:, :, :2]
            by[(system, level)] = Level(
                system=system, level=level, n=cfg.test_trials, tips=moved,
                dtw=np.array([float(r["dtw"]) for r in recs.values()]),
                z_max_delta_mm=1000.0 * np.abs(moved[:, :, 2]).max(axis=1),
                xy_reach_mm=1000.0 * np.linalg.norm(xy - xy[:, :1], axis=2).max(axis=1),
                rectangle=np.array([draws_rectangle(p, side) for p in xy]),
                commands={t: r["command"] for t, r in recs.items() if "command" in r})
    return {"levels": tuple(cfg.levels), "n": cfg.test_trials, "systems": tuple(cfg.systems), "side": side, "by": by}


def curve(analysis: dict, system: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(levels, means, standard errors, medians) of one system's thesis-sized samples."""
    lv = np.array(analysis["levels"])
    s = [analysis["by"][(system, a)].summary() for a in analysis["levels"]]
    return lv, np.array([x["mean"] for x in s]), np.array([x["sem"] for x in s]), np.array([x["median"] for x in s])


def figure_trials(a: Level, b: Level, k: int = 10) -> list[int]:
    """The trials Figure 6.5 draws (the author's rule, ICONIP2016_figures_generator.ipynb cell 13): both
    systems' n costs sorted together, every (2n / k)-th taken, their trial numbers sorted (up to k)."""
    costs = np.concatenate([a.sample, b.sample])
    ids = np.concatenate([np.arange(a.n), np.arange(b.n)])
    step = max(1, costs.size // k)
    return sorted(set(int(i) for i in ids[np.sort(costs.argsort()[::step])]))[:k]


def replay_section(analysis: dict) -> str:
    """MuJoCo position-servo replay of the stored commands at the lowest level: raw DTW by the replayed
    tip beside the FK tip's, and the replay's tip tracking error."""
    from lsmarm.robots import baxter
    from lsmarm.tasks import shape_path as _path

    ref = _path(SHAPE)
    level = analysis["levels"][0]
    lines = [f"Commands of the first trials at A_noise {level:g} played on the MuJoCo arm (position servos, "
             "2 ms per sample):", "",
             "| system | trials | raw DTW mean, FK tip (m) | raw DTW mean, MuJoCo replay (m) | "
             "replay tip error max / RMS (mm) |", "|---|---|---|---|---|"]
    for system in analysis["systems"]:
        lv = analysis["by"][(system, level)]
        trials = sorted(lv.commands)
        if not trials:
            continue
        reps = [baxter.replay(lv.commands[t]) for t in trials]
        costs = np.array([dtw(ref, r.tip[:, :2] + (ref[0] - r.tip[0, :2])) for r in reps])
        err = np.concatenate([r.tip_error for r in reps])
        lines.append(f"| {system} | {len(trials)} | {lv.dtw[trials].mean():.2f} | {costs.mean():.2f} | "
                     f"{1000 * err.max():.2f} / {1000 * np.sqrt(np.mean(err ** 2)):.2f} |")
    return "\n".join(lines)
