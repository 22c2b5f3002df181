"""Chapter 3 experiment: a liquid learns to drive the torque-controlled planar 2-DOF arm (thesis sections
3.2-3.3; methods and every choice the text leaves open: chapters/ch3/README.md).

Written on :mod:`lsmarm.experiment`:

- ``train-<set>`` (one trial per set of Tables 3.1 / 3.2): ``train_trials`` teacher-forced trials of each of
  the four lines, interleaved, of the chapter-3 liquid (structure seed 93200, exact integration, the set's
  currents and STP, the chosen refractoriness); inputs: the 6 x 50 code (destination, delayed joints, the
  previous torque) with the set's training index noise; one noisy-OLS readout for both torques
  (:class:`lsmarm.robots.planar2dof.ReachTraining`).
- ``line<n>-<set>-noise-<x>-kill-<k>`` (Group 1): closed loops of the arm (:class:`TorquePlant`,
  :class:`ReachInputMap`) at ``x`` times the set's training i_noise with ``k`` neurons killed (a fresh random
  choice per trial).
- ``line<n>-A-rkill-<r>``: Set A with ``r`` readout weights zeroed (the same neurons in both torques' weights).
- ``gen<n><p|m>-<set>``: the generalisation lines (the end of line n rotated by +-pi/16 about its start).
- ``line<n>-<set>`` (Group 2, sets J-M): their movement times and delays.
- ``line<n>-C-open-loop`` (Figure 3.14): open-loop (teacher-forced) trials of Set C's readout on its training
  inputs (the set's index noise, fresh trials): :class:`lsmarm.experiment.OpenLoop`.

Stored per trial: the hand path (forward kinematics of the arm's state after each step), the torques, NCE,
the error distance over time, the DTW of planned vs produced hand paths, the liquid's population rate per
step (and, for the first trials of Set B's intact tests, the raster for Figure 3.20); per open-loop trial, the
readout's torques at every step.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from lsmarm.backends import ClosedLoopTask
from lsmarm.encoding import arm2dof_code
from lsmarm.experiment import Condition, Ensemble, Experiment, OpenLoop, OpenLoopResult, RunResult, TeacherForcing
from lsmarm.liquid import Damage, LiquidSpec, brian_era_liquid
from lsmarm.metrics import dtw, nce
from lsmarm.params import BRIAN_ERA_PARAMS, LIFParams
from lsmarm.readout import RidgeAccumulator
from lsmarm.robots.planar2dof import (ReachInputMap, ReachTraining, TorquePlant, forward_kinematics, rotated_end,
                                      teacher, teacher_to)

from .config import BOUNDS, GENERALISATION_SETS, GROUP1, GROUP2, LINES, SETS, Ch3Config

DT_MS = 2.0
GEN_ANGLE = math.pi / 16
"""Figure 3.13: each training line's end rotated by +-pi/16 about its start."""
CLEAN_SET = "C"
"""The set whose readout is also trained without the noisy OLS's noise (Figures 3.10, 3.12; section 3.2.3.1)."""
RASTER_TRIALS = 10
"""Trials per line of Set B's intact tests whose raster is stored (Figure 3.20)."""
FIT_SET = "C"
"""The set whose readout's outputs on its training inputs Figure 3.14 shows (section 3.3.1.1)."""
OPEN = ("open", "loop")
"""The tag of the open-loop (teacher-forced) test conditions."""


def scaled_params(scale: float) -> LIFParams:
    """The chapter-3 neuron with i_noise and i_offset multiplied by ``scale`` (Table 3.1's Default/10 is 0.1)."""
    p = BRIAN_ERA_PARAMS
    return p.replace(i_noise=p.i_noise * scale, i_offset=(p.i_offset[0] * scale, p.i_offset[1] * scale))


def set_scale(config: Ch3Config, name: str) -> float:
    """The set's current factor (Set E's by ``e_scale``)."""
    return config.e_scale if name == "E" else SETS[name].scale


def set_spec(base: LiquidSpec, config: Ch3Config, name: str) -> LiquidSpec:
    """The set's liquid: the structure of ``base`` with the set's currents and STP."""
    return base.replace(params=scaled_params(set_scale(config, name)), stp=SETS[name].stp)


def delay_steps(name: str) -> int:
    """The set's proprioceptive delay in steps."""
    return int(round(SETS[name].delay_ms / DT_MS))


def group1(config: Ch3Config) -> list[str]:
    return [s for s in config.sets if s in GROUP1]


def group2(config: Ch3Config) -> list[str]:
    return [s for s in config.sets if s in GROUP2]


def generalisation(config: Ch3Config) -> list[str]:
    return [s for s in config.sets if s in GENERALISATION_SETS] if config.generalisation_trials > 0 else []


def gen_shape(n: int, sign: int) -> str:
    return f"gen{n}{'p' if sign > 0 else 'm'}"


class Ch3Experiment(Experiment):
    """Chapter 3 on the experiment layer (see the module docstring)."""

    prefix = "ch3"
    seed_key = "ch3"
    desc = "ch3"
    test_batch_size = 25

    def prepare(self) -> None:
        cfg = self.config
        mts = sorted({SETS[s].mt_ms for s in cfg.sets})
        self.teachers = {mt: {n: teacher(n, mt, DT_MS) for n in LINES} for mt in mts}
        self.codes = {}
        for mt, tch in self.teachers.items():
            taus = np.concatenate([t.tau for t in tch.values()])
            self.codes[mt] = arm2dof_code(taus.min(axis=0), taus.max(axis=0))
        self.gen_teachers = {(n, sg): teacher_to(n, rotated_end(n, sg * GEN_ANGLE), 500.0, DT_MS)
                             for n in LINES for sg in (1, -1)}
        base = brian_era_liquid(cfg.liquid_seed, refractory=cfg.refractory)
        self.specs = {s: set_spec(base, cfg, s) for s in cfg.sets}

    def store_name(self) -> str:
        return self.config.folder_name(f"ch3-{self.config.backend}")

    # ----- training
    def training_conditions(self) -> list[Condition]:
        out = [Condition("train", mode=s) for s in self.config.sets]
        if self.config.clean_readout and CLEAN_SET in self.config.sets:
            out.append(Condition("train", mode=CLEAN_SET, tags=(("clean", 1),)))
        return out

    def reach_training(self, s: str, clean: bool = False) -> ReachTraining:
        """Set ``s``'s training trials (clean: without the OLS's noise)."""
        cfg = self.config
        mt = SETS[s].mt_ms
        return ReachTraining(self.teachers[mt], self.codes[mt], delay_steps(s), SETS[s].noisy,
                             0.0 if clean else cfg.x_noise, 0.0 if clean else cfg.y_noise)

    def training(self, condition: Condition) -> TeacherForcing:
        cfg = self.config
        s = condition.mode
        mt = SETS[s].mt_ms
        clean = condition.tag("clean") is not None  # Figures 3.10 / 3.12: the readout without the OLS's noise
        cyc = self.reach_training(s, clean)
        return TeacherForcing(specs=[self.specs[s]], code=self.codes[mt], trials=cfg.train_trials * len(LINES),
                              inputs=cyc.inputs, rows=cyc.rows,
                              estimator=functools.partial(RidgeAccumulator, 0.0, min_norm=clean),
                              backend=cfg.backend)

    # ----- tests
    def test_conditions(self) -> list[Condition]:
        cfg = self.config
        out = []
        for s in group1(cfg):
            for n in LINES:
                for x in cfg.noise_levels:
                    for k in cfg.kill_levels:
                        out.append(Condition(shape=f"line{n}", mode=s, tags=(("noise", float(x)), ("kill", int(k)))))
        if "A" in cfg.sets and cfg.readout_trials > 0:
            out += [Condition(shape=f"line{n}", mode="A", tags=(("rkill", int(r)),)) for r in cfg.readout_kill
                    for n in LINES]
        out += [Condition(shape=gen_shape(n, sg), mode=s) for s in generalisation(cfg) for n in LINES for sg in (1, -1)]
        out += [Condition(shape=f"line{n}", mode=s) for s in group2(cfg) for n in LINES]
        if FIT_SET in cfg.sets and cfg.fit_trials > 0:
            out += [Condition(shape=f"line{n}", mode=FIT_SET, tags=(OPEN,)) for n in LINES]
        return out

    def test_trials(self, condition: Condition) -> int:
        cfg = self.config
        if condition.tag(OPEN[0]) is not None:
            return int(cfg.fit_trials)
        if condition.tag("rkill") is not None:
            return int(cfg.readout_trials)
        if condition.shape.startswith("gen"):
            return int(cfg.generalisation_trials)
        if condition.mode in GROUP2:
            return int(cfg.group2_trials)
        return int(cfg.test_trials)

    def teacher_of(self, condition: Condition):
        """The planned movement of a test condition (a planar2dof.Teacher)."""
        sh = condition.shape
        if sh.startswith("gen"):
            return self.gen_teachers[(int(sh[3]), 1 if sh[4] == "p" else -1)]
        return self.teachers[SETS[condition.mode].mt_ms][int(sh[4:])]

    def trial(self, condition: Condition, trial: int, seed: int) -> Ensemble | OpenLoop:
        """The open-loop conditions' trials (Figure 3.14): the set's training inputs of the line, fresh index noise
        and liquid noise, its readout read at every step; the others are closed loops (:meth:`ensemble`)."""
        if condition.tag(OPEN[0]) is None:
            return self.ensemble(condition, trial, seed)
        s = condition.mode
        return OpenLoop([self.specs[s]], self.codes[SETS[s].mt_ms],
                        functools.partial(self.reach_training(s).line_inputs, int(condition.shape[4:])),
                        self.readouts[Condition("train", mode=s)].pair(), backend=self.config.backend)

    def ensemble(self, condition: Condition, trial: int, seed: int) -> Ensemble:
        cfg = self.config
        s = condition.mode
        spec = self.specs[s]
        tch = self.teacher_of(condition)
        T = len(tch.q)
        coef, icpt = self.readouts[Condition("train", mode=s)].pair()
        rng = np.random.default_rng([int(seed), 3])  # the trial's damage draws (apart from its liquid's seed)
        rk = condition.tag("rkill")
        if rk:
            coef = coef.copy()
            coef[:, rng.permutation(spec.n)[: int(rk)]] = 0.0
        damage = None
        k = condition.tag("kill", 0)
        if k:
            alive = np.ones(spec.n, dtype=bool)
            alive[rng.permutation(spec.n)[: int(k)]] = False
            damage = [Damage(neuron_alive=alive)]
        task = ClosedLoopTask(code=self.codes[SETS[s].mt_ms], readouts=[(coef, icpt)], bias=np.zeros(2),
                              range_=np.ones(2), start=np.zeros(2), steps=T, mode="single",
                              plant=TorquePlant(tch.q[0], substeps=cfg.rk4_substeps),
                              input_map=ReachInputMap(np.tile(tch.xy[-1], (T, 1)), delay_steps(s)))
        return Ensemble([spec], task, noise_sigma=float(condition.tag("noise", 1.0)) * spec.params.i_noise,
                        damage=damage, backend=cfg.backend, options={"record_spikes": True})

    def record(self, condition: Condition, trial: int, result) -> dict:
        """Two arrays per trial (the store reads every array of 18,000 trials: fewer arrays load faster):
        ``trace`` (T, 5) the hand after each step (x, y m; forward kinematics of the arm's state, step 0 leaves
        the start), the torques (N m) and the liquid's population rate (Hz); ``scores`` (NCE, DTW m). An
        open-loop trial stores ``output`` (T + 1, 2): the readout's torques (N m) at every step, the silent last
        one included."""
        if isinstance(result, OpenLoopResult):
            return {"output": result.output}
        tch = self.teacher_of(condition)
        hand = forward_kinematics(result.state[1:, :2])
        spikes = result.spikes[0]
        out = {"trace": np.column_stack([hand, result.command[1:], spikes.mean(axis=1) / (DT_MS * 1e-3)]),
               "scores": np.array([nce(tch.xy, hand), dtw(tch.xy, hand)])}
        if (condition.mode == "B" and condition.tag("noise") == 1.0 and condition.tag("kill") == 0
                and trial < RASTER_TRIALS):
            out["raster"] = spikes.astype(np.uint8)
        return out


def run(config: Ch3Config, out: str | Path = "results", workers: int | None = None,
        progress: bool = True) -> RunResult:
    """Run (or resume) the chapter."""
    return Ch3Experiment(config).run(out, workers, progress)


# --------------------------------------------------------------------------------------------------
# analysis


def _tests(result: RunResult, **match) -> list:
    return [c for c in result.tests if all(getattr(c, k) == v if k in ("shape", "mode") else c.tag(k) == v
                                           for k, v in match.items())]


FIELDS = {"hand": ("trace", np.s_[..., 0:2]), "torque": ("trace", np.s_[..., 2:4]), "rate": ("trace", np.s_[..., 4]),
          "nce": ("scores", np.s_[..., 0]), "dtw": ("scores", np.s_[..., 1])}
"""The measures packed in a trial's record (:meth:`Ch3Experiment.record`): name -> (array, slice)."""


def field(result: RunResult, name: str, **match) -> np.ndarray:
    """One measure (:data:`FIELDS`) of every trial of the test conditions matching ``match`` (shape / mode /
    tags), stacked in condition then trial order."""
    conds = _tests(result, **match)
    if not conds:
        raise KeyError(f"no test condition matches {match}")
    arr, sl = FIELDS[name]
    return np.concatenate([np.stack([r[arr] for r in result.tests[c].values()]) for c in conds])[sl]


def analyse(result: RunResult) -> dict:
    """The chapter's measures from the stored trials: per set and line the NCE samples of every (noise,
    kill) cell, their cumulative pools (all lines), error over time, speed, rates; the readout decimation,
    the generalisation and Group 2."""
    cfg = result.config
    out = {"group1": {}, "readout": {}, "gen": {}, "group2": {}}
    for s in group1(cfg):
        cells = {}
        for x in cfg.noise_levels:
            for k in cfg.kill_levels:
                per_line = {n: field(result, "nce", shape=f"line{n}", mode=s, noise=float(x), kill=int(k))
                            for n in LINES}
                cells[(float(x), int(k))] = {"lines": per_line, "all": np.concatenate(list(per_line.values()))}
        intact = {n: {"hand": field(result, "hand", shape=f"line{n}", mode=s, noise=1.0, kill=0),
                      "rate": field(result, "rate", shape=f"line{n}", mode=s, noise=1.0, kill=0),
                      "torque": field(result, "torque", shape=f"line{n}", mode=s, noise=1.0, kill=0),
                      "dtw": field(result, "dtw", shape=f"line{n}", mode=s, noise=1.0, kill=0)}
                  for n in LINES}
        for n, d in intact.items():
            d["err"] = np.linalg.norm(d["hand"] - result.experiment.teachers[500.0][n].xy[None], axis=2)
            d["speed"] = np.linalg.norm(np.diff(d["hand"], axis=1), axis=2) / (DT_MS * 1e-3)
        rate = np.concatenate([d["rate"] for d in intact.values()]).mean(axis=0)
        out["group1"][s] = {"cells": cells, "intact": intact, "rate": rate,
                            "dips": rate_dips(rate, BOUNDS["dip_fraction"], BOUNDS["dip_half_window"])}
    if "A" in cfg.sets and cfg.readout_trials > 0:
        for r in cfg.readout_kill:
            per_line = {n: field(result, "nce", shape=f"line{n}", mode="A", rkill=int(r)) for n in LINES}
            out["readout"][int(r)] = {"lines": per_line, "all": np.concatenate(list(per_line.values())),
                                      "hand": {n: field(result, "hand", shape=f"line{n}", mode="A", rkill=int(r))
                                               for n in LINES}}
    for s in generalisation(cfg):
        per = {gen_shape(n, sg): field(result, "nce", shape=gen_shape(n, sg), mode=s) for n in LINES for sg in (1, -1)}
        hands = {gen_shape(n, sg): field(result, "hand", shape=gen_shape(n, sg), mode=s) for n in LINES
                 for sg in (1, -1)}
        out["gen"][s] = {"lines": per, "all": np.concatenate(list(per.values())), "hand": hands}
    for s in group2(cfg):
        per = {n: field(result, "nce", shape=f"line{n}", mode=s) for n in LINES}
        out["group2"][s] = {"lines": per, "all": np.concatenate(list(per.values())),
                            "hand": {n: field(result, "hand", shape=f"line{n}", mode=s) for n in LINES},
                            "torque": {n: field(result, "torque", shape=f"line{n}", mode=s) for n in LINES}}
    out["fit"] = {}
    for n in LINES:
        for c in _tests(result, shape=f"line{n}", mode=FIT_SET, open=OPEN[1]):
            out["fit"][n] = np.stack([r["output"] for r in result.tests[c].values()])
    out["rasters"] = {}
    for n in LINES:
        for c in _tests(result, shape=f"line{n}", mode="B", noise=1.0, kill=0):
            recs = [r["raster"] for r in result.tests[c].values() if "raster" in r]  # the first RASTER_TRIALS
            if recs:
                out["rasters"][n] = np.stack(recs)
    return out


def rate_dips(rate: np.ndarray, fraction: float, half_window: int) -> np.ndarray:
    """The steps at which a population rate (T,) dips (Figure 3.20's vertical white lines): below ``fraction`` of
    the median of the ``half_window`` steps on either side (steps closer than that to either end are not judged)."""
    r = np.asarray(rate, dtype=np.float64)
    h = int(half_window)
    return np.array([k for k in range(h, r.size - h)
                     if r[k] < fraction * np.median(np.concatenate([r[k - h:k], r[k + 1:k + h + 1]]))], dtype=np.int64)


def fit_scores(output: np.ndarray, target: np.ndarray) -> dict:
    """How open-loop readout outputs (trials, T, J) match their target (T, J): per output the RMSE over every
    trial's steps and R^2 = 1 - SS_res / SS_tot of the pooled steps (the target's variance over time)."""
    out = np.asarray(output, dtype=np.float64)
    y = np.broadcast_to(np.asarray(target, dtype=np.float64), out.shape)
    res = ((out - y) ** 2).sum(axis=(0, 1))
    tot = ((y - y.mean(axis=(0, 1))) ** 2).sum(axis=(0, 1))
    with np.errstate(divide="ignore", invalid="ignore"):  # a constant target: R^2 -inf (or nan for a perfect fit)
        r2 = 1.0 - res / tot
    return {"rmse": np.sqrt(res / (out.shape[0] * out.shape[1])), "r2": r2}


def sem(x: np.ndarray) -> float:
    """Standard error of the mean."""
    x = np.asarray(x, dtype=np.float64)
    return float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else float("nan")
