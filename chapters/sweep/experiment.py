"""The sweep on the experiment layer (see :mod:`chapters.sweep.config` for what a reservoir is).

- :class:`SweepExperiment`: training conditions ``train-<shape>-L<k>-r-<r>`` (one per liquid of every
  reservoir, and ``r-author`` for the author's five square liquids), test conditions
  ``<shape>-parallel-r-<r>`` of ``test_trials`` closed-loop trials each; a test trial stores its raw DTW
  (m) and its pen tip (every 10th sample).
- :class:`ConfirmExperiment`: the best reservoirs (lowest mean DTW) and the author's liquids, tested
  again on ``confirm_trials`` fresh trials (conditions ``confirm-<shape>-r-<r>``) with the readouts the
  sweep trained.
- :class:`SweepStudy`: both in turn; its result's ``parts`` holds each one's :class:`RunResult`.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lsmarm.backends import ClosedLoopTask
from lsmarm.encoding import baxter_code, baxter_index_noise, normalisation, normalise
from lsmarm.experiment import Condition, Ensemble, Experiment, RunResult, TeacherForcing
from lsmarm.liquid import bee_liquid, maass_liquid
from lsmarm.metrics import dtw
from lsmarm.params import ConnectionParams
from lsmarm.readout import RidgeAccumulator, baxter_training_rows
from lsmarm.runner import spawn_generators
from lsmarm.tasks import shape_path

from chapters.ch5.config import LIQUID_SEEDS

from .config import SweepConfig

KEY = 0x53574550  # "SWEP": the sweep's draws never coincide with another chapter's
AUTHOR = "author"
TIP_EVERY = 10
"""A test trial stores every 10th pen-tip sample (20 ms) for the figures; the cost uses every sample."""


@dataclass(frozen=True)
class Reservoir:
    """One drawn reservoir (``index`` an int, or ``"author"`` for the author's liquids)."""

    index: int | str
    neurons: int
    lam: float
    c_scale: float
    w_scale: float
    noise: float
    liquids: int

    def conn(self) -> ConnectionParams:
        base = ConnectionParams()
        return ConnectionParams(C={k: min(1.0, v * self.c_scale) for k, v in base.C.items()},
                                A={k: v * self.w_scale for k, v in base.A.items()}, lam=self.lam)

    @property
    def grid(self) -> tuple:
        return (self.neurons // 30, 5, 6)

    def params(self) -> dict:
        d = asdict(self)
        d.pop("index")
        return d


def _log_uniform(g: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(g.uniform(math.log(lo), math.log(hi)))) if hi > lo else float(lo)


def draw_reservoirs(config: SweepConfig) -> list[Reservoir]:
    """The ``config.reservoirs`` reservoirs (see the module docstring of :mod:`chapters.sweep.config`)."""
    out = []
    for r, g in enumerate(spawn_generators([config.seed, KEY], config.reservoirs)):
        neurons = 60 * int(g.integers(config.neurons_min // 60, config.neurons_max // 60 + 1))
        lam = _log_uniform(g, config.lam_min, config.lam_max)
        c_scale = _log_uniform(g, config.c_scale_min, config.c_scale_max)
        w_scale = _log_uniform(g, config.w_scale_min, config.w_scale_max)
        noise = float(g.uniform(config.noise_min, config.noise_max))
        liquids = int(g.integers(config.liquids_min, config.liquids_max + 1))
        out.append(Reservoir(r, neurons, lam, c_scale, w_scale, noise, liquids))
    return out


def author_reservoir() -> Reservoir:
    """The author's chapter-5 ensemble (per shape, his liquids for it): five Bee liquids of 600 neurons, lambda 1.2, Table 2.2's C and
    A, 1 nA noise."""
    return Reservoir(AUTHOR, 600, ConnectionParams().lam, 1.0, 1.0, 1.0, 5)


@dataclass
class ShapeSetup:
    """What every trial of a shape reads: teacher joints (T, 4) rad, normalisation bias and span (rad), the
    XY reference (m) and the offset (m) that puts the start pose's pen tip on the reference's first point."""

    teacher: np.ndarray
    bias: np.ndarray
    span: np.ndarray
    reference: np.ndarray
    offset: np.ndarray


def _rows(setup: ShapeSetup, filtered: np.ndarray) -> tuple:
    return baxter_training_rows(filtered, setup.teacher, setup.bias, setup.span, overwrite=True)


def _tag(condition: Condition):
    r = condition.tag("r")
    return r if r == AUTHOR else int(r)


class SweepExperiment(Experiment):
    """Every reservoir trained and tested (see the module docstring)."""

    prefix = "sweep"
    seed_key = "sweep"
    desc = "sweep"

    def prepare(self) -> None:
        from lsmarm.robots.baxter import pen_tip, shape_joints

        cfg = self.config
        self.reservoirs = {r.index: r for r in draw_reservoirs(cfg)}
        self.reservoirs[AUTHOR] = author_reservoir()
        self.setups = {}
        for shape in cfg.shapes:
            teacher = np.asarray(shape_joints(shape, "start"), dtype=np.float64)[: cfg.train_steps]
            bias, span = normalisation(teacher)
            ref = shape_path(shape)
            self.setups[shape] = ShapeSetup(teacher, np.asarray(bias), np.asarray(span), ref,
                                            ref[0] - np.asarray(pen_tip(teacher[0]), dtype=np.float64)[:2])
        self._cache: tuple = (None, {})
        self.test_batch_size = int(cfg.test_trials)

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_cache"] = (None, {})  # liquids are rebuilt where they run
        return state

    # ----- reservoirs
    def code(self, res: Reservoir):
        return baxter_code(n_per_joint=res.neurons // 4)

    def spec(self, r, k: int, shape: str):
        """Liquid k of reservoir r (built once per process while that reservoir's trials run); the author's
        liquids are his for ``shape`` (chapter 5's seeds), a drawn reservoir's are the same for every shape."""
        key, specs = self._cache
        if key != (r, shape if r == AUTHOR else None):
            specs = {}
            self._cache = ((r, shape if r == AUTHOR else None), specs)
        if k not in specs:
            res = self.reservoirs[r]
            if r == AUTHOR:
                specs[k] = bee_liquid(LIQUID_SEEDS[shape][k])
            else:
                g = spawn_generators([self.config.seed, KEY, int(r)], res.liquids)[k]
                specs[k] = maass_liquid(shape=res.grid, rng=g, conn=res.conn())
        return specs[k]

    def included(self) -> list:
        """The reservoirs this experiment trains: every drawn one and the author's."""
        return [r for r in self.reservoirs if r != AUTHOR] + [AUTHOR]

    # ----- conditions
    def training_conditions(self) -> list[Condition]:
        return [Condition("train", shape=s, liquid=k, tags=(("r", r),)) for r in self.included()
                for s in self.config.shapes for k in range(self.reservoirs[r].liquids)]

    def training(self, condition: Condition) -> TeacherForcing:
        cfg = self.config
        r = _tag(condition)
        res = self.reservoirs[r]
        setup = self.setups[condition.shape]
        code = self.code(res)
        clean = code.indices(normalise(setup.teacher, setup.bias, setup.span))
        return TeacherForcing(specs=[self.spec(r, condition.liquid, condition.shape)], code=code, trials=cfg.train_trials,
                              inputs=functools.partial(baxter_index_noise, clean, code),
                              rows=functools.partial(_rows, setup),
                              estimator=functools.partial(RidgeAccumulator, cfg.alpha), noise_sigma=res.noise)

    def test_conditions(self) -> list[Condition]:
        return [Condition(shape=s, mode="parallel", tags=(("r", r),)) for r in self.included() for s in self.config.shapes]

    def ensemble(self, condition: Condition, trial: int, seed: int) -> Ensemble:
        r = _tag(condition)
        res = self.reservoirs[r]
        setup = self.setups[condition.shape]
        ros = [self.readouts[Condition("train", shape=condition.shape, liquid=k, tags=(("r", r),))].pair()
               for k in range(res.liquids)]
        task = ClosedLoopTask(code=self.code(res), readouts=ros, bias=setup.bias, range_=setup.span,
                              start=setup.teacher[0], steps=self.config.steps, mode="parallel")
        return Ensemble([self.spec(r, k, condition.shape) for k in range(res.liquids)], task, noise_sigma=res.noise)

    def record(self, condition: Condition, trial: int, result) -> dict:
        from lsmarm.robots.baxter import pen_tip

        setup = self.setups[condition.shape]
        tip = np.asarray(pen_tip(result.command), dtype=np.float64)
        cost = dtw(setup.reference, tip[:, :2] + setup.offset) if np.isfinite(tip).all() else math.inf
        return {"dtw": np.float64(cost), "tip": tip[::TIP_EVERY].astype(np.float32)}


class ConfirmExperiment(SweepExperiment):
    """The chosen reservoirs and the author's liquids on fresh test trials, with the sweep's readouts."""

    desc = "sweep confirmation"

    def __init__(self, config: SweepConfig, chosen: list, readouts: dict, author_data=None):
        self.chosen = list(chosen)
        self.given = dict(readouts)
        super().__init__(config, author_data)
        self.test_batch_size = min(int(config.confirm_trials), 10)

    def included(self) -> list:
        return [r for r in self.chosen if r != AUTHOR] + [AUTHOR]

    def store_name(self) -> str:
        from lsmarm.results import experiment_name

        return experiment_name("sweep-confirm", self.store_config())

    def store_config(self) -> dict:
        return {**self.config.to_dict(), "confirmed": [str(r) for r in self.included()]}

    def given_readouts(self) -> dict:
        return {c: self.given[c] for c in self.training_conditions()}

    def test_conditions(self) -> list[Condition]:
        return [Condition(shape=s, mode="parallel", tags=(("confirm", r),)) for r in self.included()
                for s in self.config.shapes]

    def test_trials(self, condition: Condition) -> int:
        return int(self.config.confirm_trials)

    def ensemble(self, condition: Condition, trial: int, seed: int) -> Ensemble:
        r = condition.tag("confirm")
        return super().ensemble(Condition(shape=condition.shape, mode="parallel", tags=(("r", r),)), trial, seed)


def mean_costs(result: RunResult) -> dict:
    """{reservoir: {shape: per-trial raw DTW (m)}} of a sweep or confirmation run."""
    out: dict = {}
    for c, recs in result.tests.items():
        r = c.tag("r", c.tag("confirm"))
        r = r if r == AUTHOR else int(r)
        out.setdefault(r, {})[c.shape] = np.array([float(recs[t]["dtw"]) for t in sorted(recs)])
    return out


def best(costs: dict, k: int) -> list:
    """The ``k`` drawn reservoirs with the lowest mean cost over every shape (ties by index)."""
    ranked = sorted((float(np.mean([np.mean(v) for v in per.values()])), r) for r, per in costs.items() if r != AUTHOR)
    return [r for _, r in ranked[:k]]


class SweepStudy(Experiment):
    """The sweep, then the confirmation of its best reservoirs (see the module docstring)."""

    desc = "sweep"

    def run(self, out: str | Path = "results", workers: int | None = None, progress: bool = True,
            repair: bool = False) -> RunResult:
        t0 = time.perf_counter()
        start = time.strftime("%Y-%m-%dT%H:%M:%S")
        sweep = SweepExperiment(self.config, self.author_data).run(out, workers, progress, repair)
        parts = {"sweep": sweep}
        seconds = {"sweep": round(time.perf_counter() - t0, 2)}
        if self.config.confirm_top > 0:
            t1 = time.perf_counter()
            chosen = best(mean_costs(sweep), self.config.confirm_top)
            parts["confirm"] = ConfirmExperiment(self.config, chosen, sweep.readouts, self.author_data).run(
                out, workers, progress, repair)
            seconds["confirm"] = round(time.perf_counter() - t1, 2)
        import json

        notes = json.loads(sweep.store.manifest_path.read_text()).get("runs", [])
        ran = any(n.get("trials_run") for n in notes if str(n.get("time", "")) >= start)
        return RunResult(self.config, sweep.store, sweep.experiment, sweep.readouts, sweep.tests,
                         time.perf_counter() - t0, parts=parts,
                         extras={"seconds": seconds, "workers": workers, "ran": ran})
