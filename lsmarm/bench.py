"""Benchmarks (``make bench``): milliseconds per trial of the thesis's trial shapes on each backend.

Every row times the public backend call a chapter makes (reset + whole trial, or one closed-loop
call), one core unless the case says otherwise, ``runs`` repetitions after one warm-up (so Brian2's
code generation and compilation are not counted; :func:`lsmarm.backends.brian2.compile_report` has
them). ``floor_ratio`` compares a native row with the measured floor of the same trial: drawing its
Gaussian noise plus one pass over the neuron arrays per step (the 7 arrays a ``bee`` step reads, 4
it writes), in the same binary (:func:`lsmarm.backends.native.floor_ms`).

The physical limit of a case (a ``limit`` row, :data:`LIMITS`): per trial, the counts of what it has to do
(Gaussian draws, neuron updates, synaptic deliveries including the input projection's, multiply-adds of the
membrane filter, the readout and a training trial's X'X and X'y; for a liquid with Tsodyks-Markram synapses,
chapter 3's, its deliveries are STP updates), counted on one trial of the case, times the
unit cost of each, timed interleaved with the case's trials in the same run: a draw of the kernel's own
noise generator, one neuron of a branch-free AVX2 LIF pass (``_kernel.unit_update``), one scattered synaptic
add (``_kernel.unit_deliver`` over the liquid's out-lists and a trial's spikes), one multiply-add of a
512 x 512 BLAS matrix product (one thread) and one STP update (``_kernel.unit_stp``: u and x decayed from a
per-synapse table, the weighted add, the state written back, over that trial's updates as one flat list). ``limit_ratio`` is the native row over its limit: how close to what
the machine can do the case runs. ``numpy_draw_ratio`` is the native row over what numpy takes to draw the
trial's Gaussian numbers (``standard_normal``, timed alongside: issue #22's yardstick).

Cases (see :data:`CASES`; the ``scale_*`` rows scale the neurons of one open-loop liquid, 600 to 4800, and the
liquids of a ``parallel`` closed loop, 1, 5 and 10); backends register a runner per case with :func:`register`,
so another backend adds rows by registering functions. Output: a table on stdout, ``<out>/bench.md`` (the same as
markdown, each row with its machine and load) and ``<out>/bench.json``, a list of records ``{case, backend, ms_per_trial (median), min, max, runs, floor_ratio}`` plus
``threads``, ``speedup`` and ``machine_speedup`` (batch case: the floor's own speedup on 2 threads,
timed alongside, i.e. what the machine's two cores give independent work at the time), ``limit_ratio``,
``numpy_draw_ratio``, ``<part>_ms`` (a training trial's simulation, timed alongside) and ``note`` where they
apply; the limit rows carry ``counts`` and ``unit_ns``. Every record's ``meta`` names the machine (CPU model,
cores, the kernel's instruction set, the load average at the start and at the end of the run), the git revision
(``-dirty`` with uncommitted changes) and the hash of the compiled kernel that was timed.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

CASES = {
    "open_loop_1000": "1000-step open-loop trial of one 600-neuron bee liquid (spikes + filtered states)",
    "open_loop_1000_spikes": "the same trial returning the spike raster only (no filtered states)",
    "closed_single_1000": "1000-step closed-loop 'single' trial with readout",
    "closed_parallel5_2000": "2000-step closed-loop 'parallel' trial of five liquids",
    "batch_single_1000": "batch of 8 closed-loop 'single' 1000-step trials: ms per trial on 1 and 2 threads",
    "closed_ch3_250": "250-step chapter-3 closed-loop trial: the torque-driven planar arm, STP, brian1.4 rule",
    "train_trial_1000": "chapter-5 training trial: 1000-step open loop + the Ridge accumulation of its 999 rows "
                        "(X'X of 999 x 600)",
}
SCALE_NEURONS = {600: (20, 6, 5), 1200: (20, 6, 10), 2400: (20, 12, 10), 4800: (20, 24, 10)}
"""Neurons -> grid of the scaling rows' Maass liquids (one per size, seed 0)."""
SCALE_LIQUIDS = (1, 5, 10)
"""Liquids of the scaling rows' 2000-step ``parallel`` closed loops (the five bench liquids, twice for ten)."""
for _n in SCALE_NEURONS:
    CASES[f"scale_open_{_n}"] = f"1000-step open-loop trial of one {_n}-neuron Maass liquid (filtered states)"
for _L in SCALE_LIQUIDS:
    CASES[f"scale_parallel_{_L}"] = f"2000-step closed-loop 'parallel' trial of {_L} liquid(s) of 600 neurons"
TARGETS_MS = {"open_loop_1000": 1.5, "closed_single_1000": 2.0, "closed_parallel5_2000": 25.0}

TRIANGLE_SEEDS = ([1604, 4865, 5606, 394, 3298], [7526, 7407, 4280, 6879, 2611], [1279, 9653, 5715, 3570, 4335],
                  [6101, 8256, 9372, 2739, 1444], [3496, 5715, 5436, 4689, 7052])

RUNNERS: dict = {}
"""(case, backend) -> prepare(ctx) returning a zero-argument callable that runs one trial, or a dict of
several such callables keyed by a label (batch case)."""


def register(case: str, backend: str) -> Callable:
    """Decorator: register ``prepare(ctx)`` for ``case`` on ``backend``."""
    if case not in CASES:
        raise ValueError(f"case={case!r} is not allowed; choose one of {tuple(CASES)}")

    def deco(fn):
        RUNNERS[(case, backend)] = fn
        return fn

    return deco


class Context:
    """Liquids, code, inputs and tasks shared by the cases (built lazily, once)."""

    def __init__(self):
        self._specs = None
        self._code = None

    @property
    def code(self):
        if self._code is None:
            from .encoding import baxter_code

            self._code = baxter_code()
        return self._code

    def specs(self, k: int = 5):
        if self._specs is None:
            from .liquid import bee_liquid

            self._specs = [bee_liquid(s) for s in TRIANGLE_SEEDS]
        return self._specs[:k]

    def maass(self, n: int):
        """The scaling rows' Maass liquid of ``n`` neurons (:data:`SCALE_NEURONS`), built once."""
        cache = self.__dict__.setdefault("_maass", {})
        if n not in cache:
            from .liquid import maass_liquid

            cache[n] = maass_liquid(SCALE_NEURONS[n], rng=0)
        return cache[n]

    def ensemble(self, L: int):
        """``L`` bench liquids: the five, repeated as needed."""
        five = self.specs(5)
        return [five[i % len(five)] for i in range(L)]

    def inputs(self, T: int = 1000) -> np.ndarray:
        t = np.linspace(0, 2 * np.pi, T)[:, None]
        return self.code.indices(0.9 * np.sin(t * np.array([1.0, 2.0, 1.5, 0.5])))

    def chapter3(self):
        """Chapter 3's Set B liquid (STP, i_noise and i_offset / 10, the brian1.4 rule) and a 250-step task of
        line 1: the arm, the reach input map, a readout of small random weights."""
        from .backends.protocol import ClosedLoopTask
        from .encoding import arm2dof_code
        from .liquid import brian_era_liquid
        from .params import BRIAN_ERA_PARAMS
        from .robots.planar2dof import ReachInputMap, TorquePlant, teacher

        p = BRIAN_ERA_PARAMS.replace(i_noise=0.1, i_offset=(1.35, 1.45))
        spec = brian_era_liquid(93200, p, stp=True, refractory="brian1.4")
        tch = [teacher(n) for n in (1, 2, 3, 4)]
        taus = np.concatenate([t.tau for t in tch])
        rng = np.random.default_rng(0)
        task = ClosedLoopTask(code=arm2dof_code(taus.min(0), taus.max(0)),
                              readouts=[(rng.normal(0, 0.02, (2, 600)), np.zeros(2))], bias=np.zeros(2),
                              range_=np.ones(2), start=np.zeros(2), steps=250, mode="single",
                              plant=TorquePlant(tch[0].q[0], substeps=2),
                              input_map=ReachInputMap(np.tile(tch[0].xy[-1], (250, 1)), 100))
        return spec, task

    def task(self, L: int, mode: str, steps: int):
        from .backends.protocol import ClosedLoopTask

        rng = np.random.default_rng(0)
        readouts = [(rng.normal(0, 0.02, (4, 600)), rng.normal(0, 0.1, 4)) for _ in range(L)]
        return ClosedLoopTask(code=self.code, readouts=readouts, bias=np.zeros(4), range_=np.ones(4),
                              start=np.array([0.1, -0.2, 0.3, 0.0]), steps=steps, mode=mode)


# --------------------------------------------------------------------------------------------------
# native


def _native():
    from .backends.native import NativeBackend

    return NativeBackend


def _open(ctx, backend_cls, filtered: bool = True, spec=None):
    from .backends.protocol import TrialSetup

    b = backend_cls(spec if spec is not None else ctx.specs(1)[0], ctx.code)
    act = ctx.inputs(1000)
    seeds = iter(range(10 ** 9))

    def run():
        b.reset(TrialSetup(seed=next(seeds)))
        b.run(act, filtered=filtered)

    return run


def _closed(ctx, L, mode, steps, backend_cls, **options):
    from .backends.protocol import TrialSetup

    specs = ctx.ensemble(L)
    task = ctx.task(L, mode, steps)
    seeds = iter(range(10 ** 9))

    def run():
        backend_cls.closed_loop(specs, task, [TrialSetup(seed=next(seeds)) for _ in specs], **options)

    return run


@register("batch_single_1000", "native")
def _native_batch(ctx):
    from .backends.protocol import TrialSetup

    NB = _native()
    specs = ctx.specs(1)
    task = ctx.task(1, "single", 1000)
    B = 8
    seeds = iter(range(10 ** 9))

    def make(th):
        def run():
            NB.batch_closed_loop(specs, task, [[TrialSetup(seed=next(seeds))] for _ in range(B)], threads=th)

        return run

    return {"threads": {1: make(1), 2: make(2)}, "per_call_trials": B}


def _chapter3(ctx, backend_cls):
    from .backends.protocol import TrialSetup

    spec, task = ctx.chapter3()
    seeds = iter(range(10 ** 9))

    def run():
        backend_cls.closed_loop([spec], task, [TrialSetup(seed=next(seeds))])

    return run


class _Parts:
    """A trial callable with parts timed alongside it (``parts``: {label: callable}), e.g. a training trial and
    its simulation alone."""

    def __init__(self, fn: Callable, parts: dict):
        self.fn, self.parts = fn, parts

    def __call__(self):
        return self.fn()


def _teacher(ctx, T: int = 1000):
    """The bench's teacher joints (T, 4) rad and their normalisation (the inputs of :meth:`Context.inputs`)."""
    from .encoding import normalisation

    t = np.linspace(0, 2 * np.pi, T)[:, None]
    theta = 0.9 * np.sin(t * np.array([1.0, 2.0, 1.5, 0.5]))
    bias, span = normalisation(theta)
    return theta, bias, span


@register("train_trial_1000", "native")
def _native_train(ctx):
    """One chapter-5 training trial as :func:`lsmarm.experiment.fit_readout` runs it: reset, the open loop's
    filtered states, the training rows built in them, the accumulation."""
    from .backends.protocol import TrialSetup
    from .readout import RidgeAccumulator, baxter_training_rows

    b = _native()(ctx.specs(1)[0], ctx.code)
    act = ctx.inputs(1000)
    theta, bias, span = _teacher(ctx)
    acc = RidgeAccumulator(1.0)
    seeds = iter(range(10 ** 9))

    def train():
        b.reset(TrialSetup(seed=next(seeds)))
        acc.partial_fit(*baxter_training_rows(b.run(act, filtered=True).filtered, theta, bias, span, overwrite=True))

    def simulate():
        b.reset(TrialSetup(seed=next(seeds)))
        b.run(act, filtered=True)

    return _Parts(train, {"simulation": simulate})


for _n in SCALE_NEURONS:
    register(f"scale_open_{_n}", "native")(lambda ctx, n=_n: _open(ctx, _native(), spec=ctx.maass(n)))
for _L in SCALE_LIQUIDS:
    register(f"scale_parallel_{_L}", "native")(lambda ctx, L=_L: _closed(ctx, L, "parallel", 2000, _native()))

FLOOR_SHAPES = {"open_loop_1000": (600, 1000, 1), "open_loop_1000_spikes": (600, 1000, 1),
                "closed_single_1000": (600, 1000, 2), "closed_parallel5_2000": (3000, 2000, 2),
                "batch_single_1000": (600, 1000, 2), "closed_ch3_250": (600, 250, 2),
                "train_trial_1000": (600, 1000, 1),
                **{f"scale_open_{n}": (n, 1000, 1) for n in SCALE_NEURONS},
                **{f"scale_parallel_{L}": (600 * L, 2000, 2) for L in SCALE_LIQUIDS}}
"""(neurons, steps, noise rows drawn at a time, as the case's trials draw them) of each case's floor."""


def _floor_fn(case: str, trials: int = 1, threads: int = 1) -> Callable:
    """``trials`` floor runs of the case's shape per call on ``threads`` workers (new seeds each time)."""
    from .backends.native import floor_ms

    n, steps, rows = FLOOR_SHAPES[case]
    seeds = iter(range(0, 10 ** 9, trials))
    return lambda: floor_ms(n, steps, seed=next(seeds), repeats=trials, threads=threads, noise_rows=rows)


# --------------------------------------------------------------------------------------------------
# the physical limit: counts x unit costs


STP_UNIT = "stp_update"
"""The unit cost of one delivery through a Tsodyks-Markram synapse (``_kernel.unit_stp``)."""


def trial_counts(spec, code, spikes: np.ndarray, active: np.ndarray | None, filtered: bool = True,
                 readout_outputs: int = 0, gram_rows: int = 0, targets: int = 0) -> dict:
    """What one trial of one liquid does, counted: ``draws`` and ``updates`` (steps x neurons), ``deliveries``
    (every spike's out-synapses: ``spikes.sum(0) @ out-degree``; ``stp`` instead when the liquid's synapses are
    Tsodyks-Markram ones, each delivery an update of u and x besides the add), ``inputs`` (the synapses of every active
    input's projection), ``macs``: the membrane filter (steps x neurons, when ``filtered``), a readout of
    ``readout_outputs`` outputs (steps x neurons x outputs) and a training trial's accumulation of ``gram_rows``
    rows (X'X's upper triangle, N (N + 1) / 2 per row, and X'y, N x ``targets`` per row).

    spikes: (steps, N) bool raster; active: (steps, G) input indices (-1 silent), or None for no input."""
    spikes = np.asarray(spikes, dtype=bool)
    T, N = spikes.shape
    outdeg = np.bincount(np.asarray(spec.pre), minlength=N)
    deliveries = int(spikes.sum(0).astype(np.int64) @ outdeg.astype(np.int64))
    stp = deliveries if getattr(spec, "stp", False) else 0
    inputs = 0
    if active is not None and code is not None:
        fan = np.diff(code.projection(spec.inhibitory).start)
        a = np.asarray(active).ravel()
        inputs = int(fan[a[a >= 0]].sum())
    macs = T * N * (int(bool(filtered)) + int(readout_outputs)) + int(gram_rows) * (N * (N + 1) // 2 + N * int(targets))
    return {"draws": T * N, "updates": T * N, "deliveries": deliveries - stp, "inputs": inputs, "macs": macs,
            "stp": stp}


COUNT_UNITS = {"draws": "draw", "updates": "update", "deliveries": "delivery", "inputs": "input", "macs": "mac",
               "stp": STP_UNIT}
"""Which unit cost each count is charged at."""


def _sum_counts(parts: list) -> dict:
    return {k: sum(int(c[k]) for c in parts) for k in COUNT_UNITS}


def _count_open(ctx, spec, filtered=True, gram_rows=0, targets=0) -> tuple:
    from .backends.protocol import TrialSetup

    b = _native()(spec, ctx.code)
    b.reset(TrialSetup(seed=0))
    act = ctx.inputs(1000)
    spk = b.run(act, filtered=False, record_spikes=True).spikes
    return trial_counts(spec, ctx.code, spk, act, filtered, gram_rows=gram_rows, targets=targets), [(spec, spk, act)]


def _count_closed(ctx, L, mode, steps) -> tuple:
    """Counts of one closed-loop trial (seed 0 per liquid); the inputs are encoded from the recorded commands."""
    from .backends.protocol import TrialSetup
    from .encoding import normalise

    specs = ctx.ensemble(L)
    task = ctx.task(L, mode, steps)
    res = _native().closed_loop(specs, task, [TrialSetup(seed=i) for i in range(L)], record_spikes=True)
    act = ctx.code.indices(normalise(res.command[:-1], task.bias, task.range_))
    J = len(task.bias)
    parts = [trial_counts(s, ctx.code, spk, act, True, readout_outputs=J) for s, spk in zip(specs, res.spikes)]
    return _sum_counts(parts), [(s, spk, act) for s, spk in zip(specs, res.spikes)]


def _count_ch3(ctx) -> tuple:
    """Counts of one chapter-3 bench trial (seed 0), stepped through the host loop on the native backend (the
    same spikes as the kernel's torque loop) to have every step's active inputs; a readout of 2 outputs. The
    arm (two RK4 substeps of the planar dynamics per step, a few hundred operations) is left out."""
    from .backends.hostloop import HostLoop
    from .backends.protocol import TrialSetup

    spec, task = ctx.chapter3()
    loop = HostLoop([spec], task)
    sim = _native()(spec, task.code)
    sim.reset(TrialSetup(seed=0))
    act, spk = [], []
    for k in range(task.steps):
        a = loop.active(k)[0]
        act.append(a)
        spk.append(np.asarray(sim.step(a), dtype=bool))
        loop.step(k, [sim.read_filter()])
    act, spk = np.array(act), np.array(spk)
    return trial_counts(spec, task.code, spk, act, True, readout_outputs=2), [(spec, spk, act)]


LIMITS: dict = {
    "open_loop_1000": lambda ctx: _count_open(ctx, ctx.specs(1)[0]),
    "open_loop_1000_spikes": lambda ctx: _count_open(ctx, ctx.specs(1)[0], filtered=False),
    "closed_single_1000": lambda ctx: _count_closed(ctx, 1, "single", 1000),
    "closed_parallel5_2000": lambda ctx: _count_closed(ctx, 5, "parallel", 2000),
    "closed_ch3_250": _count_ch3,
    "train_trial_1000": lambda ctx: _count_open(ctx, ctx.specs(1)[0], gram_rows=999, targets=4),
    **{f"scale_open_{n}": (lambda ctx, n=n: _count_open(ctx, ctx.maass(n))) for n in SCALE_NEURONS},
    **{f"scale_parallel_{L}": (lambda ctx, L=L: _count_closed(ctx, L, "parallel", 2000)) for L in SCALE_LIQUIDS},
}
"""case -> counts(ctx) returning (counts of one trial, [(spec, spike raster, active inputs)] of its liquids)."""

UNITS = ("draw", "update", "delivery", "input", "mac")
"""The unit costs every limit row has; a case whose liquid has STP synapses also has :data:`STP_UNIT`."""
MAC_SIDE = 512


def _csr(pre: np.ndarray, post: np.ndarray, weight: np.ndarray, n_pre: int) -> tuple:
    """(start, post, weight) out-lists of synapses pre -> post, in order of pre (stable)."""
    order = np.argsort(pre, kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(pre, minlength=n_pre))]).astype(np.int64)
    return start, np.asarray(post, np.int64)[order], np.asarray(weight, np.float64)[order]


def _wall(_result) -> None:
    """None: the unit's call is timed from outside (its result is dropped)."""
    return None


def unit_fns(ctx, rasters: list, seed: int = 0) -> dict:
    """{unit: (callable, units per call)} of the unit costs of :data:`UNITS`, ``numpy_draw`` and, when the first
    liquid has STP synapses, :data:`STP_UNIT` (its synapses and that trial's spikes). A callable
    returns None (timed from outside) or the seconds its work took, timed in the kernel (the argument checks
    left out). ``rasters`` [(spec, spikes, active)]: the delivery units run over the first liquid's out-lists
    with that trial's spikes and over the input projection with its active inputs."""
    from . import _kernel

    rng = np.random.default_rng(seed)
    n = 600
    v0, io = rng.uniform(13.5, 14.9, n), rng.uniform(13.5, 14.5, n)
    noise, vr = rng.normal(0.0, 1.0, (2, n)), rng.uniform(13.8, 14.5, n)
    spec, spk, act = rasters[0]
    N = spec.n
    rec = _csr(np.asarray(spec.pre), spec.post, spec.weight, N)
    fired = np.nonzero(np.asarray(spk))[1].astype(np.int64)  # every spike's neuron, step by step
    proj = ctx.code.projection(spec.inhibitory)
    inp = (np.asarray(proj.start, np.int64), np.asarray(proj.post, np.int64), np.asarray(proj.weight, np.float64))
    active = np.asarray(act, np.int64).ravel()
    active = active[active >= 0]

    def deliver(csr, pres):
        per_call = max(int(np.diff(csr[0])[pres].sum()), 1)
        reps = max(1, 200_000 // per_call)
        return (lambda: _kernel.unit_deliver(*csr, pres, N, reps)[0]), per_call * reps

    A = rng.random((MAC_SIDE, MAC_SIDE))
    B = rng.random((MAC_SIDE, MAC_SIDE))
    draws = 600_000
    counter = iter(range(10 ** 9))
    rows = 100  # 60,000 draws per call into a 480 KB array (a trial draws a few rows at a time into a small buffer)

    def kernel_draws():
        for _ in range(draws // (rows * n)):
            _kernel.lsm_draw_noise(next(counter), rows, n, 1.0)

    units = {
        "draw": (kernel_draws, draws),
        "update": (lambda: _kernel.unit_update(v0, io, noise, vr, 1000, 2.0 / 30.0, 2.0 / 30.0, 15.0, 2,
                                               0.513, 0.716)[0], n * 1000),
        "delivery": deliver(rec, fired),
        "input": deliver(inp, active),
        "mac": (lambda: _wall(A @ B), MAC_SIDE ** 3),
        "numpy_draw": (lambda: _wall(rng.standard_normal(draws)), draws),
    }
    if getattr(spec, "stp", False):
        order = np.argsort(np.asarray(spec.pre), kind="stable")
        tm = [np.asarray(getattr(spec, k), np.float64)[order] for k in ("U", "D", "F")]
        steps, pres = np.nonzero(np.asarray(spk))
        per_call = max(int(np.diff(rec[0])[pres].sum()), 1)
        reps = max(1, 200_000 // per_call)
        units[STP_UNIT] = (lambda: _kernel.unit_stp(*rec, *tm, pres.astype(np.int64), steps.astype(np.int64),
                                                    float(spec.params.dt), N, reps)[0], per_call * reps)
    return units


def limit_ms(counts: dict, unit_ns: dict) -> float:
    """The physical limit of a trial: sum of counts x unit costs (ns), in ms (a count of 0 needs no unit cost)."""
    return sum(float(counts[c]) * float(unit_ns[u]) for c, u in COUNT_UNITS.items() if counts.get(c, 0)) / 1e6


# --------------------------------------------------------------------------------------------------
# brian2 (the same trials; runtime mode)


def _brian2():
    from .backends.brian2 import Brian2Backend

    return Brian2Backend


def _register_backend(name: str, get_cls: Callable) -> None:
    """The same trials on every backend: 1000-step open loop, closed single, closed parallel of five."""
    register("open_loop_1000", name)(lambda ctx: _open(ctx, get_cls()))
    register("open_loop_1000_spikes", name)(lambda ctx: _open(ctx, get_cls(), filtered=False))
    register("closed_single_1000", name)(lambda ctx: _closed(ctx, 1, "single", 1000, get_cls()))
    register("closed_parallel5_2000", name)(lambda ctx: _closed(ctx, 5, "parallel", 2000, get_cls()))
    register("closed_ch3_250", name)(lambda ctx: _chapter3(ctx, get_cls()))


_register_backend("native", _native)
_register_backend("brian2", _brian2)


# --------------------------------------------------------------------------------------------------


def _time(fn: Callable, runs: int) -> list[float]:
    fn()  # warm-up (compilation, caches)
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def _time_interleaved(fns: dict, runs: int) -> dict:
    """Time several callables in turn, ``runs`` rounds after one warm-up round; ms per call by key."""
    for f in fns.values():
        f()
    out = {k: [] for k in fns}
    for _ in range(runs):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            out[k].append((time.perf_counter() - t0) * 1e3)
    return out


def _record(case, backend, ms, floor=None, **extra) -> dict:
    med = statistics.median(ms)
    rec = {"case": case, "backend": backend, "ms_per_trial": med, "min": min(ms), "max": max(ms), "runs": len(ms),
           "floor_ratio": None if floor is None else med / floor}
    rec.update(extra)
    return rec


def _blas_single_thread():
    """OpenBLAS's idle worker threads spin for a while after every BLAS call (building the liquids
    makes some); on a 2-core machine they take a core from the 2-thread batch rows. Limit BLAS to one
    thread while timing (threadpoolctl comes with scikit-learn)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def run_benchmarks(backends=("native", "brian2"), cases=tuple(CASES), runs: int = 21, slow_runs: int = 3) -> list:
    """Run the registered (case, backend) pairs; returns the records. Backends that cannot be
    imported are reported as a record with ``note`` and no times."""
    with _blas_single_thread():
        return _run_benchmarks(backends, cases, runs, slow_runs)


FLOOR_NOTE = "noise + one pass over the neuron arrays per step (same binary), timed interleaved with the native rows"


def _run_benchmarks(backends, cases, runs, slow_runs) -> list:
    ctx = Context()
    records = []
    for case in cases:
        floor_fn = _floor_fn(case)
        # the native rows are timed interleaved with the floor (trial, floor, trial, floor, ...): the
        # machine's speed drifts between blocks of runs, and floor_ratio is a ratio
        floor_at = len(records)
        records.append(None)
        floor_ms_ = None
        for be in backends:
            prep = RUNNERS.get((case, be))
            if prep is None:
                continue
            try:
                fn = prep(ctx)
            except (ImportError, ValueError) as e:
                records.append({"case": case, "backend": be, "ms_per_trial": None, "min": None, "max": None,
                                "runs": 0, "floor_ratio": None, "note": f"unavailable: {e}"})
                continue
            native = be == "native"
            n_runs = runs if native else slow_runs
            if isinstance(fn, dict):
                B = fn["per_call_trials"]
                fns = dict(fn["threads"])
                if native:
                    # the floor as the same batch on 1 and 2 threads: what two cores give independent
                    # work on this machine at the time (a shared or busy second core shows here)
                    fns["floor"] = _floor_fn(case, B, 1)
                    fns["floor2"] = _floor_fn(case, B, 2)
                timed = _time_interleaved(fns, n_runs)
                if native:
                    floor_ms_ = [m / B for m in timed.pop("floor")]
                    floor2 = [m / B for m in timed.pop("floor2")]
                floor = statistics.median(floor_ms_) if native else None
                per = {}
                for th, ms in timed.items():
                    ms = [m / B for m in ms]
                    per[th] = statistics.median(ms)
                    records.append(_record(case, f"{be}-{th}thread", ms, floor, threads=th))
                records[-1]["speedup"] = per[1] / per[max(per)]
                if native:
                    machine = floor / statistics.median(floor2)
                    records[-1]["machine_speedup"] = machine
                    records[-1]["note"] = f"the floor's own 2-thread speedup at the time: {machine:.2f}x"
                continue
            if native:
                fns = {"trial": fn, "floor": floor_fn}
                parts = dict(getattr(fn, "parts", {}))
                fns.update({f"part:{k}": f for k, f in parts.items()})
                counts = rasters = None
                inner: dict = {}
                if case in LIMITS:
                    counts, rasters = LIMITS[case](ctx)
                    units = unit_fns(ctx, rasters)
                    for k, (f, _) in units.items():
                        inner[k] = []
                        fns[f"unit:{k}"] = (lambda f=f, out=inner[k]: out.append(f()))
                timed = _time_interleaved(fns, n_runs)
                ms, floor_ms_ = timed["trial"], timed["floor"]
                rec = _record(case, be, ms, statistics.median(floor_ms_))
                for k in parts:
                    rec[f"{k}_ms"] = statistics.median(timed[f"part:{k}"])
                if counts is not None:
                    unit_ns = {}
                    for k in units:  # the kernel's own timing where it gives one (after the warm-up call)
                        own = [x for x in inner[k][1:] if x is not None]
                        ms_k = [1e3 * x for x in own] if own else timed[f"unit:{k}"]
                        unit_ns[k] = 1e6 * statistics.median(ms_k) / units[k][1]
                    lim = limit_ms(counts, unit_ns)
                    rec["limit_ratio"] = rec["ms_per_trial"] / lim
                    rec["numpy_draw_ratio"] = rec["ms_per_trial"] / (counts["draws"] * unit_ns["numpy_draw"] / 1e6)
                    records.append({"case": case, "backend": "limit", "ms_per_trial": lim, "min": None, "max": None,
                                    "runs": n_runs, "floor_ratio": None, "counts": counts, "unit_ns": unit_ns,
                                    "note": "counts x unit costs: " + ", ".join(
                                        f"{u} {unit_ns[u]:.3g} ns" for u in (*UNITS, STP_UNIT) if u in unit_ns)})
            else:
                rec = _record(case, be, _time(fn, n_runs))
            if case in TARGETS_MS:
                rec["target_ms"] = TARGETS_MS[case]
            records.append(rec)
            print(f"  {case:24s} {be:16s} {rec['ms_per_trial']:10.3f} ms", file=sys.stderr, flush=True)
        if floor_ms_ is None:  # no native row: the floor on its own
            floor_ms_ = [floor_fn() for _ in range(7)]
        records[floor_at] = _record(case, "floor", floor_ms_, note=FLOOR_NOTE)
    if "brian2" in backends and "closed_single_1000" in cases:
        try:  # Brian2's first-run cost (code generation / compilation), measured in fresh processes
            from .backends.brian2 import brian2_bench_rows

            records += brian2_bench_rows()
        except (ImportError, ValueError, OSError) as e:
            records.append({"case": "closed_single_1000", "backend": "brian2-first-run", "ms_per_trial": None,
                            "min": None, "max": None, "runs": 0, "floor_ratio": None, "note": f"unavailable: {e}"})
    return records


def format_table(records: list) -> str:
    """A plain-text table of the records."""
    head = f"{'case':24s} {'backend':16s} {'ms/trial':>10s} {'min':>9s} {'max':>9s} {'runs':>5s} {'floor x':>8s} {'target':>7s} {'extra'}"
    lines = [head, "-" * len(head)]
    for r in records:
        def f(x, w, p=3):
            return f"{x:{w}.{p}f}" if isinstance(x, (int, float)) and x is not None else f"{'-':>{w}s}"
        extra = []
        if r.get("speedup") is not None:
            extra.append(f"speedup {r['speedup']:.2f}x")
        if r.get("limit_ratio") is not None:
            extra.append(f"{r['limit_ratio']:.2f}x its limit, {r['numpy_draw_ratio']:.2f}x numpy's draws")
        if r.get("simulation_ms") is not None:
            extra.append(f"simulation alone {r['simulation_ms']:.3f} ms")
        if r.get("note"):
            extra.append(r["note"])
        lines.append(f"{r['case']:24s} {r['backend']:16s} {f(r['ms_per_trial'], 10)} {f(r['min'], 9)} {f(r['max'], 9)} "
                     f"{r['runs']:5d} {f(r.get('floor_ratio'), 8, 2)} {f(r.get('target_ms'), 7, 1)} {'; '.join(extra)}")
    return "\n".join(lines)


def format_markdown(records: list) -> str:
    """The records as a markdown table, one row per case and backend, each number with the machine and the
    load it was measured under (the README's speed table)."""
    def num(x, p=3):
        return "-" if x is None else f"{x:.{p}g}"

    lines = ["| case | backend | ms per trial (median) | / floor | / limit | / numpy's draws | machine, load |",
             "|---|---|---|---|---|---|---|"]
    for r in records:
        m = (r.get("meta") or {}).get("machine") or {}
        la = (r.get("meta") or {}).get("load_average_start") or m.get("load_average")
        where = f"{m.get('cpu', '?')} ({m.get('isa', '?')}), load {la[0]:.1f}" if la else f"{m.get('cpu', '?')}"
        extra = f" (speedup {r['speedup']:.2f}x)" if r.get("speedup") is not None else ""
        lines.append(f"| {r['case']} | {r['backend']} | {num(r['ms_per_trial'])}{extra} | {num(r.get('floor_ratio'))} | "
                     f"{num(r.get('limit_ratio'))} | {num(r.get('numpy_draw_ratio'))} | {where} |")
    return "\n".join(lines)


def machine() -> dict:
    """The machine a run ran on: CPU model, logical cores (and how many this process may use), the kernel's
    instruction set, the platform, Python and the load average at the time (wall times depend on it)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        from . import _kernel

        isa = _kernel.lsm_set_isa("auto")
    except Exception as e:  # the kernel is not built: say so rather than guess
        isa = f"n/a ({type(e).__name__})"
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        usable = os.cpu_count()
    load = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    return {"cpu": model, "cores": os.cpu_count(), "usable_cores": usable, "isa": isa, "machine": platform.machine(),
            "platform": platform.platform(), "python": platform.python_version(), "load_average": load}


def machine_line() -> str:
    """:func:`machine` in one line, for a report: CPU model, cores, the kernel's instruction set and the load
    average when it was called (a run's wall time depends on what else the machine ran)."""
    m = machine()
    load = ", ".join(f"{x:.1f}" for x in m["load_average"]) if m["load_average"] else "n/a"
    return (f"{m['cpu']}, {m['cores']} cores (kernel: {m['isa']}), load average {load} (1, 5, 15 min) when the "
            "report was written")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="figures/bench", help="folder for bench.json (default figures/bench)")
    ap.add_argument("--backends", default="native,brian2", help="comma-separated backends (default native,brian2)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated cases from {tuple(CASES)}")
    ap.add_argument("--runs", type=int, default=21, help="timed runs per native row (median reported)")
    ap.add_argument("--slow-runs", type=int, default=3, help="timed runs per row of the other backends")
    a = ap.parse_args(argv)
    cases = [c for c in a.cases.split(",") if c]
    bad = [c for c in cases if c not in CASES]
    if bad:
        ap.error(f"unknown case(s) {bad}; choose from {tuple(CASES)}")
    if a.runs < 1 or a.slow_runs < 1:
        ap.error("--runs and --slow-runs must be >= 1")
    load_start = machine()["load_average"]
    recs = run_benchmarks([b for b in a.backends.split(",") if b], cases, a.runs, a.slow_runs)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from . import _kernel

    from .results import code_fingerprint, git_revision

    meta = {"isa": _kernel.lsm_set_isa("auto"), "time": time.strftime("%Y-%m-%d %H:%M:%S"), "machine": machine(),
            "load_average_start": load_start, "git_revision": git_revision(),
            "kernel": code_fingerprint().get("kernel")}  # the compiled module's hash: which binary was timed
    for r in recs:
        r.setdefault("meta", meta)
    (out / "bench.json").write_text(json.dumps(recs, indent=1))
    (out / "bench.md").write_text(format_markdown(recs) + "\n")
    print(format_table(recs))
    m = meta["machine"]
    loads = [", ".join(f"{x:.1f}" for x in la) if la else "n/a" for la in (load_start, m["load_average"])]
    print(f"\nmachine: {m['cpu']}, {m['cores']} cores (kernel: {m['isa']}); load average {loads[0]} at the start, "
          f"{loads[1]} at the end (1, 5, 15 min); revision {meta['git_revision']}")
    print(f"\nwrote {out / 'bench.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
