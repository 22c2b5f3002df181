"""Benchmarks (``make bench``): milliseconds per trial of the thesis's trial shapes on each backend.

Every row times the public backend call a chapter makes (reset + whole trial, or one closed-loop
call), one core unless the case says otherwise, ``runs`` repetitions after one warm-up (so Brian2's
code generation and compilation are not counted; :func:`lsmarm.backends.brian2.compile_report` has
them). ``floor_ratio`` compares a native row with the measured floor of the same trial: drawing its
Gaussian noise plus one pass over the neuron arrays per step (the 7 arrays a ``bee`` step reads, 4
it writes), in the same binary (:func:`lsmarm.backends.native.floor_ms`).

Cases (see :data:`CASES`); backends register a runner per case with :func:`register`, so another
backend adds rows by registering functions. Output: a table on stdout and ``<out>/bench.json``, a
list of records ``{case, backend, ms_per_trial (median), min, max, runs, floor_ratio}`` plus
``threads``, ``speedup`` and ``machine_speedup`` (batch case: the floor's own speedup on 2 threads,
timed alongside, i.e. what the machine's two cores give independent work at the time) and ``note``
where they apply.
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
}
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


def _open(ctx, backend_cls, filtered: bool = True):
    from .backends.protocol import TrialSetup

    b = backend_cls(ctx.specs(1)[0], ctx.code)
    act = ctx.inputs(1000)
    seeds = iter(range(10 ** 9))

    def run():
        b.reset(TrialSetup(seed=next(seeds)))
        b.run(act, filtered=filtered)

    return run


def _closed(ctx, L, mode, steps, backend_cls, **options):
    from .backends.protocol import TrialSetup

    specs = ctx.specs(5)[:L]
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


FLOOR_SHAPES = {"open_loop_1000": (600, 1000, 1), "open_loop_1000_spikes": (600, 1000, 1),
                "closed_single_1000": (600, 1000, 2), "closed_parallel5_2000": (3000, 2000, 2),
                "batch_single_1000": (600, 1000, 2), "closed_ch3_250": (600, 250, 2)}
"""(neurons, steps, noise rows drawn at a time, as the case's trials draw them) of each case's floor."""


def _floor_fn(case: str, trials: int = 1, threads: int = 1) -> Callable:
    """``trials`` floor runs of the case's shape per call on ``threads`` workers (new seeds each time)."""
    from .backends.native import floor_ms

    n, steps, rows = FLOOR_SHAPES[case]
    seeds = iter(range(0, 10 ** 9, trials))
    return lambda: floor_ms(n, steps, seed=next(seeds), repeats=trials, threads=threads, noise_rows=rows)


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
                timed = _time_interleaved({"trial": fn, "floor": floor_fn}, n_runs)
                ms, floor_ms_ = timed["trial"], timed["floor"]
                rec = _record(case, be, ms, statistics.median(floor_ms_))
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
        if r.get("note"):
            extra.append(r["note"])
        lines.append(f"{r['case']:24s} {r['backend']:16s} {f(r['ms_per_trial'], 10)} {f(r['min'], 9)} {f(r['max'], 9)} "
                     f"{r['runs']:5d} {f(r.get('floor_ratio'), 8, 2)} {f(r.get('target_ms'), 7, 1)} {'; '.join(extra)}")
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
    recs = run_benchmarks([b for b in a.backends.split(",") if b], cases, a.runs, a.slow_runs)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from . import _kernel

    meta = {"isa": _kernel.lsm_set_isa("auto"), "time": time.strftime("%Y-%m-%d %H:%M:%S"), "machine": machine()}
    for r in recs:
        r.setdefault("meta", meta)
    (out / "bench.json").write_text(json.dumps(recs, indent=1))
    print(format_table(recs))
    print(f"\nwrote {out / 'bench.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
