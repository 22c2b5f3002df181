"""The experiment layer: the one way a chapter is written.

A chapter is its configuration (the thesis's tables), its conditions, its figures and its report
rows. Everything else -- validation, the command line, result folders, seeds, the training loop,
closed-loop test trials and the worker pool -- lives here and in :mod:`lsmarm.runner`.

Configuration. A chapter's configuration is a frozen dataclass deriving from :class:`ChapterConfig`
whose fields are declared with :func:`param` (default, help text, unit, allowed range or choices),
in the spirit of scikit-learn's declared parameter constraints. From that one declaration come
validation (a message that names the field and the allowed values), :meth:`ChapterConfig.to_dict`,
:meth:`ChapterConfig.replace`, the result folder's name and the command line
(:meth:`Chapter.main`: ``python -m chapters.chN --help`` lists every field with its default and unit).

Conditions and results. A :class:`Condition` is a typed value (stage, shape, mode, liquid, level,
tags) whose :attr:`Condition.name` is the folder (and seed key) of its trials. A run returns a
:class:`RunResult`: the configuration, the store, the experiment (its prepared setups), the trained
readouts and their fits, and the test records by condition.

Trials. :class:`Experiment` is what a chapter subclasses: it prepares its setups, names its training
conditions (each a :class:`TeacherForcing`: which liquids, which inputs, which target rows, which
estimator) and its test conditions (each trial an :class:`Ensemble`: liquids, a closed-loop task,
noise; or an :class:`OpenLoop`: the liquids driven by given inputs, as in training, and a trained
readout read from them, nothing fed back), and says what a test trial stores. :meth:`Experiment.run`
trains, tests and resumes through :func:`lsmarm.runner.run_trials`; seeds derive from (root seed, seed
key, condition name, trial) and, within a trial, by :func:`lsmarm.runner.child_seeds`.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from . import backends
from .backends import ClosedLoopResult, ClosedLoopTask, TrialSetup
from .encoding import PopulationCode
from .liquid import Damage, LiquidSpec
from .readout import RidgeAccumulator
from .results import ResultStore, experiment_name
from .runner import check_scheduler, check_workers, child_seeds, one_blas_thread, run_trials, using_scheduler

# --------------------------------------------------------------------------------------------------
# declared parameters

_KINDS = ("int", "float", "str", "bool", "tuple")


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


@dataclass(frozen=True)
class Param:
    """The declaration of one configuration field: what it means and which values it allows.

    kind: int | float | str | bool | tuple. low / high: inclusive bounds (``low_open`` / ``high_open``
    make them exclusive) for numbers. choices: allowed values (of every element, for a tuple).
    unit: shown in help and messages. help: one line. flag: the command-line option (default
    ``--field-name``). min_len: the fewest elements of a tuple."""

    kind: str
    help: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    flag: str | None = None
    min_len: int = 1

    def allowed(self) -> str:
        """The allowed values, as a message says them."""
        if self.choices is not None:
            return f"one of {tuple(self.choices)}"
        if self.kind in ("int", "float"):
            lo = "-inf" if self.low is None else _num(self.low)
            hi = "inf" if self.high is None else _num(self.high)
            lb = "(" if self.low_open or self.low is None else "["
            rb = ")" if self.high_open or self.high is None else "]"
            what = "integers in " if self.kind == "int" else ""
            return f"{what}{lb}{lo}, {hi}{rb}" + (f" {self.unit}" if self.unit else "")
        return self.kind

    def check(self, name: str, value: Any) -> Any:
        """``value`` converted to the field's type, or ``ValueError`` naming ``name`` and the allowed values."""
        if self.kind == "tuple":
            if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
                raise ValueError(f"{name}={value!r} must be a sequence; allowed elements {self.allowed()}")
            items = tuple(value)
            if self.choices is not None:
                bad = [v for v in items if v not in self.choices]
                if bad:
                    raise ValueError(f"{name}={list(items)} has unknown {name} {bad}; allowed {list(self.choices)}")
            if len(items) < self.min_len:
                raise ValueError(f"{name}={list(items)} must hold at least {self.min_len} element(s)")
            if len(set(items)) != len(items):
                raise ValueError(f"{name}={list(items)} repeats an element")
            return items
        if self.kind == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{name}={value!r} must be True or False")
            return bool(value)
        if self.kind == "str":
            if not isinstance(value, str) or (self.choices is not None and value not in self.choices):
                raise ValueError(f"{name}={value!r} is not allowed; choose one of {tuple(self.choices or ())}")
            return value
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(f"{name}={value!r} must be a number; allowed {self.allowed()}")
        if self.kind == "int":
            if isinstance(value, (float, np.floating)) and not float(value).is_integer():
                raise ValueError(f"{name}={value!r} is out of range; allowed {self.allowed()}")
            if isinstance(value, (float, np.floating)) and not math.isfinite(value):
                raise ValueError(f"{name}={value!r} is out of range; allowed {self.allowed()}")
            x: Any = int(value)
        else:
            x = float(value)
            if not math.isfinite(x):
                raise ValueError(f"{name}={value!r} is out of range; allowed {self.allowed()}")
        if ((self.low is not None and (x <= self.low if self.low_open else x < self.low))
                or (self.high is not None and (x >= self.high if self.high_open else x > self.high))):
            raise ValueError(f"{name}={value!r} is out of range; allowed {self.allowed()}")
        if self.choices is not None and x not in self.choices:
            raise ValueError(f"{name}={value!r} is not allowed; choose one of {tuple(self.choices)}")
        return x


def param(default: Any, help: str, *, kind: str | None = None, unit: str = "", low: float | None = None,
          high: float | None = None, low_open: bool = False, high_open: bool = False, choices=None,
          flag: str | None = None, min_len: int = 1):
    """A declared configuration field (a ``dataclasses.field`` carrying its :class:`Param`)."""
    if kind is None:
        kind = {bool: "bool", int: "int", float: "float", str: "str", tuple: "tuple"}.get(type(default))
    if kind not in _KINDS:
        raise TypeError(f"param kind must be one of {_KINDS}, got {kind!r} (default {default!r})")
    p = Param(kind, help, unit, low, high, low_open, high_open, None if choices is None else tuple(choices),
              flag, min_len)
    p.check("default", default)
    return field(default=default, metadata={"param": p})


@dataclass(frozen=True)
class ChapterConfig:
    """Base of every chapter's configuration: fields declared with :func:`param`, validated on creation.

    Subclasses add fields and, for rules that tie fields together, override :meth:`check`."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            p = f.metadata.get("param")
            if p is not None:
                object.__setattr__(self, f.name, p.check(f.name, getattr(self, f.name)))
        self.check()

    def check(self) -> None:
        """Rules between fields (raise ``ValueError`` naming them); none by default."""

    @classmethod
    def params(cls) -> list[tuple[str, Any, Param]]:
        """(name, default, declaration) of every declared field, in declaration order."""
        return [(f.name, f.default, f.metadata["param"]) for f in dataclasses.fields(cls) if "param" in f.metadata]

    def to_dict(self) -> dict:
        """JSON-ready configuration (what a result store's manifest records)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}

    def replace(self, **changes) -> "ChapterConfig":
        """A copy with ``changes`` applied (validated); an unknown name is refused."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(f"unknown configuration field(s) {unknown}; allowed {sorted(names)}")
        return dataclasses.replace(self, **changes)

    def variant(self, base: "ChapterConfig", ignore: Sequence[str] = ()) -> str:
        """A readable name of how this configuration differs from ``base`` (``""`` when it does not):
        ``ik-vertical_seed-3``; fields in ``ignore`` are left out. Chapters put a variant's figures and
        report in a folder of this name, so they never overwrite the thesis run's."""
        a, b = self.to_dict(), base.to_dict()
        parts = []
        for k in a:
            if k in ignore or a[k] == b.get(k):
                continue
            v = a[k]
            v = "+".join(map(str, v)) if isinstance(v, list) else str(v)
            parts.append(f"{k.replace('_', '-')}-{v}")
        return "_".join(parts)

    def folder_name(self, prefix: str) -> str:
        """The result folder of this configuration: ``prefix`` plus a hash of the whole configuration
        (and the numerics version), so a changed parameter gets its own folder and the same one resumes."""
        return experiment_name(prefix, self.to_dict())


# --------------------------------------------------------------------------------------------------
# conditions and results


@dataclass(frozen=True)
class Condition:
    """One condition of an experiment: its trials share everything but their index and seed.

    stage: ``train`` or ``test``. shape, mode, liquid (index), level (a noise or damage level), tags
    ((key, value) pairs a chapter adds, e.g. ``(("set", "B"),)``). ``name`` joins the parts that are
    set: ``train-square-L3``, ``square-parallel``, ``square-modular-noise-1.5``."""

    stage: str = "test"
    shape: str | None = None
    mode: str | None = None
    liquid: int | None = None
    level: float | None = None
    tags: tuple = ()

    def __post_init__(self) -> None:
        if self.stage not in ("train", "test"):
            raise ValueError(f"stage={self.stage!r} is not allowed; choose one of ('train', 'test')")
        object.__setattr__(self, "tags", tuple((str(k), v) for k, v in self.tags))

    @property
    def name(self) -> str:
        parts = ["train"] if self.stage == "train" else []
        parts += [p for p in (self.shape, self.mode) if p is not None]
        if self.liquid is not None:
            parts.append(f"L{int(self.liquid)}")
        for k, v in self.tags:
            parts.append(f"{k}-{v:g}" if isinstance(v, float) else f"{k}-{v}")
        if self.level is not None:
            parts.append(f"{self.level:g}")
        return "-".join(parts)

    def tag(self, key: str, default: Any = None) -> Any:
        """The value of tag ``key`` (or ``default``)."""
        return dict(self.tags).get(key, default)


@dataclass
class Readout:
    """A trained linear readout: coef (J, N), intercept (J,) and its training fit (r2, rmse per
    output, n_rows)."""

    coef: np.ndarray
    intercept: np.ndarray
    fit: dict = field(default_factory=dict)

    def pair(self) -> tuple[np.ndarray, np.ndarray]:
        """(coef, intercept), as a :class:`ClosedLoopTask` takes readouts."""
        return self.coef, self.intercept


@dataclass
class RunResult:
    """What a run gives analysis, figures and reports.

    readouts / tests are keyed by :class:`Condition`; ``tests[c]`` maps trial index to the stored
    record (field -> array) in trial order. parts: the results of the experiments a composite one
    ran ({name: RunResult}); extras: what an experiment computed besides its trials."""

    config: ChapterConfig
    store: ResultStore
    experiment: "Experiment"
    readouts: dict
    tests: dict
    seconds: float
    parts: dict = field(default_factory=dict)
    extras: dict = field(default_factory=dict)

    def test(self, **match) -> dict[int, dict[str, np.ndarray]]:
        """The records of the one test condition whose fields equal ``match`` (e.g. shape=, mode=)."""
        hits = [c for c in self.tests if all(getattr(c, k) == v for k, v in match.items())]
        if len(hits) != 1:
            raise KeyError(f"{len(hits)} test conditions match {match}; conditions: {[c.name for c in self.tests]}")
        return self.tests[hits[0]]

    def stack(self, field_name: str, **match) -> np.ndarray:
        """One field of every trial of the matching test condition, stacked in trial order."""
        recs = self.test(**match)
        return np.stack([r[field_name] for r in recs.values()])

    def readout(self, **match) -> Readout:
        """The readout trained for the one training condition matching ``match``."""
        hits = [c for c in self.readouts if all(getattr(c, k) == v for k, v in match.items())]
        if len(hits) != 1:
            raise KeyError(f"{len(hits)} training conditions match {match}")
        return self.readouts[hits[0]]


# --------------------------------------------------------------------------------------------------
# trials


@dataclass
class TeacherForcing:
    """How one readout is trained from teacher-forced (open-loop) trials.

    specs: the liquid(s) whose filtered states, concatenated in order, are the readout's inputs (one
    for a per-liquid readout, several for a monolithic one).
    inputs(rng) -> (T, G) active input indices of one trial (the rng draws its input noise).
    input_noise: ``shared`` (every liquid of a trial sees the same input indices) or ``per-liquid``
    (liquid l draws its own from ``child_seeds(input seed, L)[l]``: the same teacher values, independent
    input noise, as when each liquid's training trials are simulated separately and concatenated).
    rows(filtered) -> (X, y) training rows of one trial (``filtered`` is that trial's own new array, used for
    nothing else: rows may build X in it, ``baxter_training_rows(..., overwrite=True)``). estimator() -> an
    accumulator with ``partial_fit(X, y)`` and ``readout() -> (readout with coef_ / intercept_, fit dict)``.
    Trial i of a readout of seed s uses ``child_seeds(s, trials)[i]``, split by ``child_seeds`` into
    one network seed per liquid and then the input-noise seed."""

    specs: Sequence[LiquidSpec]
    code: PopulationCode
    trials: int
    inputs: Callable[[np.random.Generator], np.ndarray]
    rows: Callable[[np.ndarray], tuple]
    estimator: Callable[[], Any] = RidgeAccumulator
    noise_sigma: float | None = None
    backend: str = "native"
    options: dict = field(default_factory=dict)
    input_noise: str = "shared"

    def __post_init__(self):
        if self.input_noise not in INPUT_NOISE:
            raise ValueError(f"input_noise={self.input_noise!r} is not allowed; choose one of {INPUT_NOISE}")


INPUT_NOISE = ("shared", "per-liquid")
"""How the liquids of one training trial get their input noise (:class:`TeacherForcing`)."""


@dataclass
class OpenLoop:
    """One open-loop (teacher-forced) test trial: the liquids are driven by given inputs, as in training, and
    a trained readout is read from their filtered states at every step; nothing is fed back. This is how a
    readout's fit is judged on fresh trials of its training inputs (e.g. thesis Figure 3.14).

    specs, code, inputs, input_noise, noise_sigma, backend, options: as :class:`TeacherForcing` (``inputs(rng)
    -> (T, G)`` active input indices of the trial; the rng draws its input noise). readout: ``(coef (J,
    sum N), intercept (J,))`` over the liquids' filtered states concatenated in order (as a
    :class:`TeacherForcing` of several liquids trains it). damage: one :class:`Damage` (or None) per liquid.
    A trial of seed s runs as a training trial of seed s does: ``child_seeds(s, L + 1)`` gives one network seed
    per liquid and then the input-noise seed."""

    specs: Sequence[LiquidSpec]
    code: PopulationCode
    inputs: Callable[[np.random.Generator], np.ndarray]
    readout: tuple
    noise_sigma: float | None = None
    damage: Sequence[Damage | None] | None = None
    input_noise: str = "shared"
    backend: str = "native"
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.input_noise not in INPUT_NOISE:
            raise ValueError(f"input_noise={self.input_noise!r} is not allowed; choose one of {INPUT_NOISE}")


@dataclass
class OpenLoopResult:
    """One open-loop test trial: output (T, J) the readout at every step; filtered and spikes: per liquid
    (T, N) filtered states and spike rasters (bool)."""

    output: np.ndarray
    filtered: list
    spikes: list


@dataclass
class Ensemble:
    """One closed-loop test trial: the liquids, the task and each liquid's noise / damage.

    Liquid l of a trial of seed s starts from ``TrialSetup(seed=child_seeds(s, L)[l], ...)``. noise: optional
    per-liquid supplied noise arrays ((steps, N) nA, ``TrialSetup.noise``; None entries draw their own), so
    that two backends can run a trial on the very same noise."""

    specs: Sequence[LiquidSpec]
    task: ClosedLoopTask
    noise_sigma: float | None = None
    damage: Sequence[Damage | None] | None = None
    noise: Sequence[np.ndarray | None] | None = None
    backend: str = "native"
    options: dict = field(default_factory=dict)


def fit_readout(tf: TeacherForcing, seed: int) -> dict[str, np.ndarray]:
    """Train one readout as ``tf`` says; returns coef, intercept, r2, rmse, n_rows (arrays to store).

    The accumulation runs on one BLAS thread: the runner already runs one training trial per core, and
    OpenBLAS's own threads on top of that halve the speed (the results are the same bits)."""
    with one_blas_thread():
        return _fit_readout(tf, seed)


def _teacher_forced(sims: list, tf: TeacherForcing | OpenLoop, seed: int, damage=None) -> list:
    """One teacher-forced trial of seed ``seed`` of every liquid (a :class:`TrialResult` each): liquid l from
    ``child_seeds(seed, L + 1)[l]``, the input noise from the last seed (``tf.input_noise`` says whether the
    liquids share one draw); damage: one entry per liquid or None."""
    L = len(sims)
    seeds = child_seeds(seed, L + 1)
    if tf.input_noise == "per-liquid" and L > 1:
        actives = [tf.inputs(np.random.default_rng(k)) for k in child_seeds(seeds[L], L)]
    else:
        actives = [tf.inputs(np.random.default_rng(seeds[L]))] * L
    out = []
    for sim, net_seed, active, d in zip(sims, seeds[:L], actives, damage or [None] * L):
        sim.reset(TrialSetup(seed=net_seed, noise_sigma=tf.noise_sigma, damage=d))
        out.append(sim.run(active, filtered=True))
    return out


def _fit_readout(tf: TeacherForcing, seed: int) -> dict[str, np.ndarray]:
    specs = list(tf.specs)
    L = len(specs)
    sims = [backends.get(tf.backend)(s, tf.code, **{"threads": 1, **tf.options}) for s in specs]
    acc = tf.estimator()
    for s in child_seeds(seed, int(tf.trials)):
        states = [r.filtered for r in _teacher_forced(sims, tf, s)]
        acc.partial_fit(*tf.rows(states[0] if L == 1 else np.hstack(states)))
    readout, fit = acc.readout()
    return {"coef": readout.coef_, "intercept": readout.intercept_, "r2": fit["r2"], "rmse": fit["rmse"],
            "n_rows": np.int64(fit["n_rows"])}


def run_ensemble(ens: Ensemble, seed: int) -> ClosedLoopResult:
    """One closed-loop trial of ``ens`` from ``seed``."""
    L = len(ens.specs)
    damage = list(ens.damage) if ens.damage is not None else [None] * L
    if len(damage) != L:
        raise ValueError(f"damage must hold one entry per liquid ({L}), got {len(damage)}")
    noise = list(ens.noise) if ens.noise is not None else [None] * L
    if len(noise) != L:
        raise ValueError(f"noise must hold one entry per liquid ({L}), got {len(noise)}")
    setups = [TrialSetup(seed=s, noise_sigma=ens.noise_sigma, damage=d, noise=z)
              for s, d, z in zip(child_seeds(seed, L), damage, noise)]
    return backends.get(ens.backend).closed_loop(list(ens.specs), ens.task, setups, **{"threads": 1, **ens.options})


def run_open_loop(ol: OpenLoop, seed: int) -> OpenLoopResult:
    """One open-loop (teacher-forced) trial of ``ol`` from ``seed``: the liquids run as in a training trial of
    this seed and the readout is applied to their filtered states at every step."""
    specs = list(ol.specs)
    L = len(specs)
    damage = list(ol.damage) if ol.damage is not None else None
    if damage is not None and len(damage) != L:
        raise ValueError(f"damage must hold one entry per liquid ({L}), got {len(damage)}")
    n = sum(s.n for s in specs)
    coef, icpt = (np.asarray(a, dtype=np.float64) for a in ol.readout)
    if coef.ndim != 2 or coef.shape[1] != n or icpt.shape != (coef.shape[0],):
        raise ValueError(f"readout must be (coef (J, {n}), intercept (J,)) over the {L} liquid(s)' states, got "
                         f"coef {coef.shape} and intercept {icpt.shape}")
    sims = [backends.get(ol.backend)(s, ol.code, **{"threads": 1, **ol.options}) for s in specs]
    res = _teacher_forced(sims, ol, seed, damage)
    filtered = [r.filtered for r in res]
    X = filtered[0] if L == 1 else np.hstack(filtered)
    return OpenLoopResult(X @ coef.T + icpt, filtered, [r.spikes for r in res])


def train_trial(experiment: "Experiment", condition: Condition, trial: int, seed: int) -> dict:
    """The runner's training trial: fit the readout of ``condition`` (a top-level function: it runs in workers)."""
    return fit_readout(experiment.training(condition), seed)


def test_trial(experiment: "Experiment", condition: Condition, trial: int, seed: int) -> dict:
    """The runner's test trial: one closed loop (an :class:`Ensemble`) or open loop (an :class:`OpenLoop`) of
    ``condition``, as :meth:`Experiment.trial` says; the experiment says what is stored."""
    t = experiment.trial(condition, trial, seed)
    result = run_open_loop(t, seed) if isinstance(t, OpenLoop) else run_ensemble(t, seed)
    return experiment.record(condition, trial, result)


test_trial.__test__ = False  # (not a pytest test)
closed_loop_trial = test_trial
"""The earlier name of :func:`test_trial`."""


class Experiment:
    """What a chapter subclasses (see the module docstring).

    Override :meth:`prepare` (build setups from ``self.config``), :meth:`training_conditions` and
    :meth:`training`, :meth:`test_conditions`, :meth:`ensemble` (and :meth:`trial`, for conditions tested
    open-loop) and :meth:`record`; set ``prefix``
    (the result folder's readable part) and ``seed_key`` (seeds derive from it; None = the folder's
    name). Readouts that are not trained here (e.g. the author's) come from :meth:`given_readouts`."""

    prefix: str = "experiment"
    seed_key: str | None = None
    desc: str = "experiment"
    test_batch_size: int = 1
    """Test trials per stored batch (a chapter of many short trials stores them in larger batches: the store
    writes its manifest per batch; seeds derive from the trial index, so results do not depend on it)."""

    def __init__(self, config: ChapterConfig, author_data: str | Path | None = None):
        self.config = config
        self.author_data = author_data
        self.readouts: dict = {}
        self.prepare()

    # ----- what a chapter provides
    def prepare(self) -> None:
        """Build what every trial reads (teachers, liquids, ...)."""

    def training_conditions(self) -> list[Condition]:
        """The readouts to train (one trial each); none by default."""
        return []

    def training(self, condition: Condition) -> TeacherForcing:
        """How the readout of ``condition`` is trained."""
        raise NotImplementedError

    def given_readouts(self) -> dict:
        """{training condition: Readout} used instead of training (e.g. the author's); none by default."""
        return {}

    def test_conditions(self) -> list[Condition]:
        raise NotImplementedError

    def test_trials(self, condition: Condition) -> int:
        """Trials of a test condition."""
        return int(self.config.test_trials)

    def ensemble(self, condition: Condition, trial: int, seed: int) -> Ensemble:
        raise NotImplementedError

    def trial(self, condition: Condition, trial: int, seed: int) -> Ensemble | OpenLoop:
        """The test trial of ``condition``: a closed loop (default: :meth:`ensemble`) or, for a condition the
        chapter tests open-loop, an :class:`OpenLoop`."""
        return self.ensemble(condition, trial, seed)

    def record(self, condition: Condition, trial: int, result: ClosedLoopResult | OpenLoopResult) -> dict:
        """The fields stored for one test trial (default: the command of a closed loop, the readout's output
        of an open loop)."""
        if isinstance(result, OpenLoopResult):
            return {"output": result.output}
        return {"command": result.command}

    # ----- the store
    def store_name(self) -> str:
        return self.config.folder_name(self.prefix)

    def store_config(self) -> dict:
        return self.config.to_dict()

    # ----- the run
    def run(self, out: str | Path = "results", workers: int | None = None, progress: bool = True,
            repair: bool = False) -> RunResult:
        """Train (or load) the readouts, run (or resume) the tests; return the typed result. repair:
        recompute the trials of stored batches that fail their checks (:func:`lsmarm.runner.run_trials`)."""
        t0 = time.perf_counter()
        workers = check_workers(workers)
        store = ResultStore(out, self.store_name(), self.store_config())
        root = int(getattr(self.config, "seed", 0))
        given = self.given_readouts()
        readouts = dict(given)
        train = [c for c in self.training_conditions() if c not in given]
        if train:
            trained = run_trials(train_trial, store, self, {c.name: c for c in train}, 1, workers=workers,
                                 batch_size=1, progress=progress, root_seed=root, desc=f"{self.desc} training",
                                 seed_key=self.seed_key, repair=repair)
            for c in train:
                rec = trained[c.name][0]
                readouts[c] = Readout(rec["coef"], rec["intercept"],
                                      {"r2": rec["r2"], "rmse": rec["rmse"], "n_rows": int(rec["n_rows"])})
        self.readouts = readouts
        conds = self.test_conditions()
        n = {c.name: self.test_trials(c) for c in conds}
        done = run_trials(test_trial, store, self, {c.name: c for c in conds}, n, workers=workers,
                          batch_size=int(self.test_batch_size),
                          progress=progress, root_seed=root, desc=f"{self.desc} tests", seed_key=self.seed_key,
                          repair=repair)
        seconds = time.perf_counter() - t0
        store.note(wall_seconds=round(seconds, 2), workers=workers)
        return RunResult(self.config, store, self, readouts, {c: done[c.name] for c in conds}, seconds)


# --------------------------------------------------------------------------------------------------
# the command line of every chapter


def _flag(name: str, p: Param) -> str:
    return p.flag or "--" + name.replace("_", "-")


def _cli_type(p: Param):
    return {"int": int, "float": float, "str": str, "tuple": str}[p.kind]


def _help(default: Any, p: Param) -> str:
    d = " ".join(map(str, default)) if isinstance(default, tuple) else default
    unit = f" {p.unit}" if p.unit else ""
    allowed = f"; allowed {p.allowed()}" if p.kind != "bool" else ""
    return f"{p.help} (default {d}{unit}{allowed})"


@dataclass
class Outputs:
    """What a chapter's ``outputs`` function gives back: lines to print, files written and the report's
    rows (a chapter's combine function reads the rows of several root seeds)."""

    lines: list = field(default_factory=list)
    files: list = field(default_factory=list)
    rows: list = field(default_factory=list)


@dataclass
class Chapter:
    """A chapter as a command: its configuration class, presets, experiment and outputs.

    presets: {name: config}; the first is the default and each other one is a flag (``--demo``).
    experiment(config, author_data) -> an :class:`Experiment`. outputs(result, folder, figures=bool)
    -> :class:`Outputs` (figures and report). folder(config, preset, base) -> where figures and the
    report go (``base`` is ``--figures`` or None). ``main`` is the whole command line."""

    prog: str
    description: str
    config: type
    presets: dict
    experiment: Callable
    outputs: Callable
    folder: Callable
    combine: Callable | None = None
    """combine({seed: Outputs}, folder) -> Outputs: what ``--seeds`` writes after running every seed."""

    def parser(self) -> argparse.ArgumentParser:
        ap = argparse.ArgumentParser(prog=self.prog, description=self.description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
        names = list(self.presets)
        if len(names) > 1:
            g = ap.add_mutually_exclusive_group()
            for name in names[1:]:
                c = self.presets[name]
                diff = {k: v for k, v in c.to_dict().items() if v != self.presets[names[0]].to_dict()[k]}
                g.add_argument(f"--{name}", action="store_true",
                               help=f"the {name} preset: " + ", ".join(f"{k}={v}" for k, v in diff.items()))
        cfg = ap.add_argument_group("configuration (defaults are the thesis's)")
        base = self.presets[names[0]]
        for name, _, p in self.config.params():
            default = getattr(base, name)
            if p.kind == "bool":
                cfg.add_argument(_flag(name, p), dest=name, action=argparse.BooleanOptionalAction, default=None,
                                 help=_help(default, p))
            else:
                cfg.add_argument(_flag(name, p), dest=name, type=_cli_type(p), default=None,
                                 nargs="+" if p.kind == "tuple" else None, metavar=name.upper(),
                                 help=_help(default, p))
        run = ap.add_argument_group("running")
        run.add_argument("--out", default="results", help="results folder (default results/)")
        run.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
        run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                         help="run the trials on the Dask scheduler at ADDRESS (tcp://host:8786) instead of the "
                              "local pool; results are stored here, the same bits (default: LSMARM_SCHEDULER, "
                              "else the local pool)")
        run.add_argument("--figures", default=None, help="figures and report folder")
        run.add_argument("--no-figures", action="store_true", help="skip the figures (the report is still written)")
        run.add_argument("--author-data", default=None, help="the author's data folder (or set LSMARM_AUTHOR_DATA)")
        run.add_argument("--quiet", action="store_true", help="no progress bars")
        run.add_argument("--repair", action="store_true",
                         help="set aside stored batches that fail their checks (corrupt, missing, foreign, or all "
                              "when the manifest is unreadable) and recompute exactly their trials")
        if any(n == "seed" for n, _, _ in self.config.params()):
            run.add_argument("--seeds", default=None, metavar="S1,S2,...",
                             help="run the whole chapter once per root seed (overrides --seed) and write each "
                                  "conclusion's verdict per seed")
        return ap

    def config_from(self, args: argparse.Namespace) -> tuple[str, ChapterConfig]:
        """(preset name, configuration) from parsed arguments."""
        names = list(self.presets)
        preset = next((n for n in names[1:] if getattr(args, n, False)), names[0])
        changes = {}
        for name, _, p in self.config.params():
            v = getattr(args, name)
            if v is None:
                continue
            if p.kind == "tuple" and p.choices is not None and all(isinstance(c, int) for c in p.choices):
                try:
                    v = [int(x) for x in v]
                except ValueError:
                    raise ValueError(f"{name}={v} must be integers; allowed {p.allowed()}") from None
            changes[name] = tuple(v) if p.kind == "tuple" else v
        return preset, self.presets[preset].replace(**changes)

    def main(self, argv=None) -> int:
        args = self.parser().parse_args(argv)
        try:
            preset, cfg = self.config_from(args)
            seeds = None
            if getattr(args, "seeds", None):
                try:
                    seeds = [int(x) for x in str(args.seeds).split(",") if x.strip()]
                except ValueError:
                    raise ValueError(f"--seeds {args.seeds!r} must be comma-separated integers") from None
                if not seeds or len(set(seeds)) != len(seeds):
                    raise ValueError(f"--seeds {args.seeds!r} must name at least one seed, each once")
                configs = [cfg.replace(seed=s) for s in seeds]
            else:
                configs = [cfg]
            workers = check_workers(args.workers)
            scheduler = check_scheduler(args.scheduler if args.scheduler is not None
                                        else os.environ.get("LSMARM_SCHEDULER"))
            out = Path(args.out)
            if out.exists() and not out.is_dir():
                raise ValueError(f"--out {out} is a file; give a folder")
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        t0 = time.perf_counter()
        done = {}
        for c in configs:
            try:
                exp = self.experiment(c, args.author_data)
                with using_scheduler(scheduler):
                    result = exp.run(out=out, workers=workers, progress=not args.quiet, repair=args.repair)
            except (ValueError, FileNotFoundError) as e:
                print(f"error: {e}", file=sys.stderr)
                return 2
            except KeyboardInterrupt:
                print(f"\ninterrupted: finished trials are stored under {out}/; run the same command again to "
                      "resume", file=sys.stderr)
                return 130
            folder = Path(self.folder(c, preset, args.figures))
            if seeds is not None and args.figures and c.seed != self.presets[preset].seed:
                folder = folder / f"seed-{c.seed}"  # (without --figures the folder names the seed already)
            res = self.outputs(result, folder, figures=not args.no_figures)
            if seeds is not None:
                print(f"== root seed {c.seed}")
            for line in res.lines:
                print(line)
            print(f"results: {result.store.folder}; {time.perf_counter() - t0:.1f} s")
            done[c.seed if seeds is not None else None] = res
        if seeds is not None and self.combine is not None:
            base = Path(self.folder(cfg.replace(seed=self.presets[preset].seed), preset, args.figures))
            for line in self.combine(done, base).lines:
                print(line)
        return 0


__all__ = ["Chapter", "ChapterConfig", "Condition", "Ensemble", "Experiment", "OpenLoop", "OpenLoopResult", "Outputs",
           "Param", "Readout", "RunResult", "TeacherForcing", "child_seeds", "fit_readout", "param", "run_ensemble",
           "run_open_loop", "closed_loop_trial", "test_trial", "train_trial"]
