"""Chapter 7 experiment: chapter 6's Modular and Monolithic systems under decimation of connections,
neurons and whole columns (thesis sections 7.2-7.3).

Written on :mod:`lsmarm.experiment`, on top of chapter 6 (:class:`chapters.ch6.experiment.Ch6Experiment`):

- the readouts are chapter 6's. With ``readouts="ours"`` they come from chapter 6's own run:
  :class:`ReadoutSource` is chapter 6's experiment with chapter 6's configuration (:func:`ch6_config`),
  chapter 6's seed key and training conditions and no test condition, run in chapter 6's result
  folder, so the readouts chapter 6 stored are loaded (or trained there, bit for bit as chapter 6
  trains them, when absent). With ``readouts="author"`` they are the author's ICONIP2016 readouts.
- test conditions ``square-<system>-decimated-<experiment>-<level>`` (``test_trials`` each) and the
  intact baseline ``square-<system>-decimated-intact-0``: closed loops of ``steps`` steps from the
  start joints at noise A_noise x noise_sigma, the damage redrawn for every trial from the trial's seed
  (:func:`damage_rng`, :func:`draw_damage`). A trial stores its raw DTW against the square, its pen's
  start, what was damaged and, for the single-column experiment and the baseline (Figure 7.6), its
  pen path.

:func:`analyse` turns the stored trials into per-level costs; :func:`welch` is the thesis's test.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lsmarm.backends import ClosedLoopTask
from lsmarm.experiment import Condition, Ensemble, RunResult
from lsmarm.liquid import (Damage, damage_neurons_per_column, damage_one_column, drop_synapses, kill_columns)
from lsmarm.metrics import dtw
from lsmarm.results import experiment_name as _store_name
from lsmarm.runner import child_seeds

from chapters import reporting as R
from chapters.ch6.config import THESIS as CH6_THESIS
from chapters.ch6.experiment import N_LIQUIDS, SHAPE, Ch6Experiment, train_condition

from .config import AUTHOR_START, EXPERIMENTS, FAIL_DTW_M, INTACT, Ch7Config

PATH_EXPERIMENTS = ("column", INTACT)
"""Conditions whose trials store their pen path (Figure 7.6: the single-column levels and 0)."""


# --------------------------------------------------------------------------------------------------
# damage


def removed_count(n: int, fraction: float, rule: str = "truncate") -> int:
    """How many of ``n`` synapses a ``fraction`` removes: ``int(n x fraction)`` (``truncate``, the author's
    IJCNN2017-2 DATA-TESTER-*-Decimated_Internal_Connections notebooks, cell 20:
    ``exc_w[disconnected_pre_e[:int(NoEXCC*percentage_terminated)]]=0.0``) or ``round(n x fraction)``
    (``round``, the library's :func:`lsmarm.liquid.drop_synapses`)."""
    if not 0.0 <= float(fraction) <= 1.0:
        raise ValueError(f"fraction={fraction} is out of range; allowed [0, 1]")
    if rule == "truncate":
        return int(int(n) * float(fraction))
    if rule == "round":
        return int(round(float(fraction) * int(n)))
    raise ValueError(f"rule={rule!r} is not allowed; choose one of ('truncate', 'round')")


def truncated_synapse_mask(spec, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Synapse mask (S,) with ``int(n x fraction)`` of the excitatory-pre and, separately, of the
    inhibitory-pre synapses removed at random: the author's rule on the library's mask (the same draws as
    :func:`lsmarm.liquid.drop_synapses`, which rounds instead)."""
    if not 0.0 <= float(fraction) <= 1.0:
        raise ValueError(f"fraction={fraction} is out of range; allowed [0, 1]")
    alive = np.ones(spec.n_synapses, dtype=bool)
    from_inh = spec.inhibitory[spec.pre]
    for group in (np.nonzero(~from_inh)[0], np.nonzero(from_inh)[0]):
        k = removed_count(group.size, fraction, "truncate")
        alive[rng.choice(group, size=k, replace=False)] = False
    return alive


def synapse_damage(specs, fraction: float, rng: np.random.Generator, rule: str = "truncate") -> list[Damage]:
    """Remove ``fraction`` of each column's E-pre and of its I-pre synapses, by ``rule`` (``round`` is the
    library's :func:`lsmarm.liquid.damage_synapses_per_column`)."""
    if rule == "round":
        return [Damage(synapse_alive=drop_synapses(s, fraction, rng)) for s in specs]
    if rule != "truncate":
        raise ValueError(f"rule={rule!r} is not allowed; choose one of ('truncate', 'round')")
    return [Damage(synapse_alive=truncated_synapse_mask(s, fraction, rng)) for s in specs]


def damage_rng(seed: int) -> np.random.Generator:
    """The generator a trial's damage is drawn from: the trial seed's child ``N_LIQUIDS`` (children
    ``0 .. N_LIQUIDS - 1`` are the liquids' network seeds, :func:`lsmarm.experiment.run_ensemble`), so the
    damage is independent of the liquids' noise and reproducible from the trial's seed."""
    return np.random.default_rng(child_seeds(int(seed), N_LIQUIDS + 1)[N_LIQUIDS])


@dataclass
class Drawn:
    """One trial's damage: per-liquid :class:`~lsmarm.liquid.Damage` (or None), the columns kept
    (``ClosedLoopTask.column_alive``, None = all) and what to store: column_alive (L,) bool,
    neurons_killed (L,), synapses_removed (L, 2) [E-pre, I-pre]."""

    damage: list | None
    column_alive: np.ndarray | None
    info: dict


def draw_damage(experiment: str, level: float, specs, rng: np.random.Generator, rule: str = "truncate") -> Drawn:
    """The damage of one trial of ``experiment`` at ``level`` (% of connections, neurons, neurons in one
    column, or whole columns), drawn from ``rng`` with the library's damage functions."""
    L = len(specs)
    damage = None
    alive = None
    if experiment == "connections":
        damage = synapse_damage(specs, float(level) / 100.0, rng, rule)
    elif experiment == "neurons":
        damage = damage_neurons_per_column(specs, int(level), rng)
    elif experiment == "column":
        damage = damage_one_column(specs, int(level), rng)
    elif experiment == "columns":
        alive = kill_columns(L, int(level), rng)
    elif experiment != INTACT:
        raise ValueError(f"experiment={experiment!r} is not allowed; choose one of {EXPERIMENTS + (INTACT,)}")
    killed = np.zeros(L, dtype=np.int16)
    removed = np.zeros((L, 2), dtype=np.int32)
    for k, (d, s) in enumerate(zip(damage or [None] * L, specs)):
        if d is not None and d.neuron_alive is not None:
            killed[k] = int((~d.neuron_alive).sum())
        if d is not None and d.synapse_alive is not None:
            from_inh = s.inhibitory[s.pre]
            removed[k] = [int((~d.synapse_alive & ~from_inh).sum()), int((~d.synapse_alive & from_inh).sum())]
    info = {"column_alive": np.ones(L, dtype=bool) if alive is None else alive.copy(), "neurons_killed": killed,
            "synapses_removed": removed}
    return Drawn(damage, alive, info)


# --------------------------------------------------------------------------------------------------
# chapter 6's readouts


def ch6_config(config: Ch7Config):
    """Chapter 6's configuration whose training gives this run's readouts (``config`` a chapter-7 or chapter-6
    configuration): chapter 6's thesis preset with this run's training fields (so the defaults name chapter 6's own result folder), always trained on the
    native backend (the thesis's simulator; ``backend`` here selects only the tests' simulator)."""
    return CH6_THESIS.replace(systems=tuple(config.systems), train_trials=config.train_trials,
                              train_steps=config.train_steps, noise_sigma=config.noise_sigma, alpha=config.alpha,
                              readouts=config.readouts, seed=config.seed, ik=config.ik, teacher=config.teacher,
                              train_input=config.train_input,
                              backend="native")


class ReadoutSource(Ch6Experiment):
    """Chapter 6's experiment with no test condition: running it loads chapter 6's stored readouts from
    its result folder (the same name, configuration, seed key and training conditions as chapter 6's
    own run) or trains them there exactly as chapter 6 does."""

    def test_conditions(self) -> list[Condition]:
        return []


# --------------------------------------------------------------------------------------------------
# the experiment


def intact_condition(system: str) -> Condition:
    return Condition(shape=SHAPE, mode=system, level=0.0, tags=(("decimated", INTACT),))


def damage_condition(experiment: str, system: str, level: float) -> Condition:
    return Condition(shape=SHAPE, mode=system, level=float(level), tags=(("decimated", experiment),))


def experiment_name(config: Ch7Config) -> str:
    """The result folder's name (readable parts plus a hash of the configuration without its figure-only
    fields)."""
    return _store_name(f"ch7-{'-'.join(config.systems)}-{config.backend}-{config.readouts}", config.results_dict())


class Ch7Experiment(Ch6Experiment):
    """Chapter 7 on the experiment layer (see the module docstring). Inherits chapter 6's preparation,
    training conditions and author readouts; runs chapter 6's training through :class:`ReadoutSource`."""

    prefix = "ch7"
    seed_key = "ch7"
    desc = "ch7"

    def prepare(self) -> None:
        self.source = ReadoutSource(ch6_config(self.config), self.author_data)
        self.setup = self.source.setup
        self.code = self.source.code
        self._given: dict = {}
        self._drawn = None
        self.readout_store: str | None = None

    def store_name(self) -> str:
        return experiment_name(self.config)

    def store_config(self) -> dict:
        return self.config.results_dict()

    def given_readouts(self) -> dict:
        if self.config.readouts == "author":
            return super().given_readouts()
        return dict(self._given)

    def run(self, out: str | Path = "results", workers: int | None = None, progress: bool = True,
            repair: bool = False) -> RunResult:
        """Chapter 6's readouts (loaded from, or trained into, chapter 6's result folder under ``out``), then
        this chapter's tests; ``parts["ch6"]`` is chapter 6's part and ``seconds`` covers both."""
        t0 = time.perf_counter()
        parts = {}
        if self.config.readouts == "ours":
            src = self.source.run(out, workers, progress, repair)
            src.store.close()  # chapter 6's folder is free again
            self._given = dict(src.readouts)
            self.readout_store = str(src.store.folder)
            parts["ch6"] = src
        result = super().run(out, workers, progress, repair)
        result.parts.update(parts)
        result.seconds = time.perf_counter() - t0
        return result

    # ----- tests
    def test_conditions(self) -> list[Condition]:
        cfg = self.config
        out = []
        for system in cfg.systems:
            if cfg.baseline:
                out.append(intact_condition(system))
            for e in cfg.experiments:
                out += [damage_condition(e, system, lv) for lv in cfg.levels(e)]
        return out

    def test_trials(self, condition: Condition) -> int:
        return int(self.config.test_trials)

    def start_joints(self) -> np.ndarray:
        """The closed loop's start (rad): the author's chapter-7 start with his readouts, else the teacher's
        first sample (chapter 6's)."""
        if self.config.readouts == "author":
            return np.array(AUTHOR_START, dtype=np.float64)
        return self.setup.teacher[0]

    def ensemble(self, condition: Condition, trial: int, seed: int) -> Ensemble:
        cfg = self.config
        s = self.setup
        drawn = draw_damage(condition.tag("decimated"), condition.level, s.specs, damage_rng(seed), cfg.connection_rule)
        self._drawn = (condition.name, int(trial), drawn.info)
        if condition.mode == "monolithic":
            readouts = [self.readouts[train_condition("monolithic")].pair()]
        else:
            readouts = [self.readouts[train_condition("modular", k)].pair() for k in range(N_LIQUIDS)]
        task = ClosedLoopTask(code=self.code, readouts=readouts, bias=s.bias, range_=s.span, start=self.start_joints(),
                              steps=cfg.steps, mode=condition.mode, column_alive=drawn.column_alive)
        return Ensemble(list(s.specs), task, noise_sigma=cfg.noise_level * cfg.noise_sigma, damage=drawn.damage,
                        backend=cfg.backend)

    def record(self, condition: Condition, trial: int, result) -> dict:
        """The raw DTW against the square (the pen tip by forward kinematics, translated so its start is the
        square's first point), the tip's start, the trial's damage and, for Figure 7.6's conditions, the pen
        path relative to its start (float32, m)."""
        from lsmarm.robots.baxter import pen_tip

        if self._drawn is None or self._drawn[:2] != (condition.name, int(trial)):
            raise RuntimeError(f"record({condition.name}, {trial}) without its ensemble's damage")
        tip = np.asarray(pen_tip(result.command), dtype=np.float64)
        ref = self.setup.reference
        rec = {"dtw": np.float64(dtw(ref, tip[:, :2] + (ref[0] - tip[0, :2]))), "start": tip[0].copy(),
               **self._drawn[2]}
        if condition.tag("decimated") in PATH_EXPERIMENTS:
            rec["xy"] = (tip[:, :2] - tip[0, :2]).astype(np.float32)
        return rec


def run(config: Ch7Config, out: str | Path = "results", workers: int | None = None, progress: bool = True,
        author_data: str | Path | None = None) -> RunResult:
    """Run (or resume) the chapter."""
    return Ch7Experiment(config, author_data).run(out, workers, progress)


# --------------------------------------------------------------------------------------------------
# analysis


@dataclass
class Level:
    """One system at one damage level over its n trials: raw DTW (n,) m, the damage each trial drew
    (column_alive (n, L), neurons_killed (n, L), synapses_removed (n, L, 2)) and, where stored, the pen
    paths (n, steps + 1, 2) m relative to their start."""

    experiment: str
    system: str
    level: float
    dtw: np.ndarray
    column_alive: np.ndarray
    neurons_killed: np.ndarray
    synapses_removed: np.ndarray
    xy: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.dtw.size)

    @property
    def failed(self) -> np.ndarray:
        """Trials that do not draw the square (raw DTW >= FAIL_DTW_M)."""
        return self.dtw >= FAIL_DTW_M

    def summary(self) -> dict:
        """Mean, standard error (ddof 1), median, failed trials."""
        x = self.dtw
        return {"mean": float(x.mean()), "sem": float(x.std(ddof=1) / np.sqrt(x.size)), "median": float(np.median(x)),
                "failed": int(self.failed.sum())}


def analyse(result: RunResult) -> dict:
    """{"by": {(experiment, system, level): Level}, "intact": {system: Level}, "systems", "experiments",
    "levels": {experiment: levels}, "n"}. Checks that every trial of a condition started at the same pen
    position (the DTW each worker computed with its own start is then the author's, who translated a
    level's trials by trial 0's start)."""
    cfg = result.config
    by = {}
    intact = {}
    for c, recs in result.tests.items():
        rows = list(recs.values())
        starts = np.stack([r["start"] for r in rows])
        if not np.array_equal(starts, np.broadcast_to(starts[0], starts.shape)):
            raise ValueError(f"{c.name}: the trials do not all start at trial 0's tip")
        e = c.tag("decimated")
        lv = Level(e, c.mode, float(c.level), np.array([float(r["dtw"]) for r in rows]),
                   np.stack([r["column_alive"] for r in rows]), np.stack([r["neurons_killed"] for r in rows]),
                   np.stack([r["synapses_removed"] for r in rows]),
                   np.stack([r["xy"] for r in rows]) if "xy" in rows[0] else None)
        if e == INTACT:
            intact[c.mode] = lv
        else:
            by[(e, c.mode, float(c.level))] = lv
    return {"by": by, "intact": intact, "systems": tuple(cfg.systems), "experiments": tuple(cfg.experiments),
            "levels": {e: tuple(float(x) for x in cfg.levels(e)) for e in cfg.experiments}, "n": cfg.test_trials}


def level(analysis: dict, experiment: str, system: str, lv: float) -> Level | None:
    """The :class:`Level` of one system at one level (0 = the intact baseline, if it ran)."""
    if float(lv) == 0.0:
        return analysis["intact"].get(system)
    return analysis["by"].get((experiment, system, float(lv)))


def welch(analysis: dict, experiment: str, lv: float, seed: int = 0) -> R.Comparison:
    """The thesis's test at one level (section 7.2.6.3, DWT-TESTER cell 14): ``ttest_ind(Monolithic,
    Modular, equal_var=False)`` (t > 0: Modular's mean lower, i.e. better), with the rank test and the
    difference of means (Monolithic - Modular) with its bootstrap interval."""
    mono, mod = level(analysis, experiment, "monolithic", lv), level(analysis, experiment, "modular", lv)
    return R.compare(mono.dtw, mod.dtw, seed=seed)


def error_bar(x: np.ndarray, rule: str, n_levels: int) -> float:
    """The bar of one level's mean: ``sem``, the standard error over its trials (std ddof 1 / sqrt(n)), or
    ``author``, the author's std (ddof 0) / sqrt(number of levels) (DWT-TESTER cell 13)."""
    x = np.asarray(x, dtype=np.float64)
    if rule == "sem":
        return float(x.std(ddof=1) / np.sqrt(x.size))
    if rule == "author":
        return float(x.std() / np.sqrt(n_levels))
    raise ValueError(f"rule={rule!r} is not allowed; choose one of ('sem', 'author')")


def curve(analysis: dict, experiment: str, system: str, rule: str = "sem"):
    """(levels, means, error bars, medians) of one system over one experiment's damaged levels."""
    lv = analysis["levels"][experiment]
    xs = [level(analysis, experiment, system, a).dtw for a in lv]
    return (np.array(lv), np.array([x.mean() for x in xs]), np.array([error_bar(x, rule, len(lv)) for x in xs]),
            np.array([np.median(x) for x in xs]))
