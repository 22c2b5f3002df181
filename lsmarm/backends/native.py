"""Native backend: the C++ LSM simulator (``lsmarm._kernel``), the fast way to run every experiment.

Implements :class:`~lsmarm.backends.protocol.Backend` for the three step semantics of
:mod:`lsmarm.params` (``"bee"``, ``"exact"``, ``"spinnaker"``), with whole trials, closed loops and
batches of trials run in C++ (the GIL released, a thread pool for batches). Units: ms, mV, nA, nF.

Arithmetic. The step semantics are written once, in :mod:`lsmarm.params` (the order of operations
of every semantics); the kernel evaluates them with the per-step constants of :func:`step_constants`
(multiplications by precomputed ``dt/tau`` factors and exact propagators instead of divisions every
step), in IEEE float64 without contraction, so the numpy reference simulator
(:mod:`lsmarm.backends.reference`) agrees with it bit for bit. Two implementation details: the
``bee`` refractory timer is kept as a count of the steps a neuron is still held, counted once per
model by the timer recursion's own double arithmetic (the same holds; a hold of more than 65535
steps is refused); the ``spinnaker`` refractory period is ``ceil(tau_refrac/dt)`` ticks.

Randomness: the per-trial constants are those of :func:`lsmarm.liquid.trial_constants` with
``numpy.random.default_rng(seed)`` (unless given), drawn by the kernel's copy of numpy's SeedSequence,
PCG64 and uniform (``native/numpy_rng.cpp``; the same bits, tested against numpy). The noise (``sigma N(0, 1)`` nA per neuron per
step) and the ``exact`` semantics' reset draws are counter-based: a pure function of (seed, step,
neuron) (wyrand words, two 32-bit draws each, through a 256-layer ziggurat; ``native/noise.cpp``),
so a trial is the same on any thread and in any batch; :func:`draw_noise` and :func:`draw_resets`
return the very same numbers as arrays, e.g. to drive another backend identically. Supplied arrays (``TrialSetup.noise``, ``TrialSetup.reset_draws``,
(steps, N); row k used in step k, the last row repeating) replace them.

Membrane filter: the recursion of :func:`lsmarm.readout.filter_states`, ``x = x e + spike`` with the
same ``e`` (:func:`lsmarm.readout.filter_decay`), so the states equal ``filter_states`` of the spikes
bit for bit; the AVX-512 bee loop feeds it in its own pass over the neurons. The closed loop's
readout dot product sums with fused multiply-adds in 8 interleaved partial sums (lane ``i % 8`` of the
global neuron index, combined ``((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7))``, the same on every
instruction set), so it differs from ``numpy``'s ``@`` in the last bits only.

Speed: the per-neuron loops, the noise generator and the readout dot run on the
widest instruction set the CPU has (AVX-512 F/DQ/VL/BW, else AVX2 with FMA, else SSE2; ``_kernel.lsm_set_isa``
forces one), each computing the same IEEE operations in the same order, so results do not depend on
it (tests/test_kernel.py checks every available set). Spike delivery is a branch-free two-pass copy
and add in the order above, over one record per synapse (target and weight; 8 bytes when every weight
is a float32 value, as in Bee's liquids); contiguous input projections are added as dense vectors
read from one pool of weights (a population code's shifted tuning curves share it); the noise is
drawn one step at a time in the open loop and two in the closed loop; the AVX-512 bee loop feeds the
filter and writes the states row (streaming stores into 64-byte aligned rows) and the raster row
in its own pass. Batches run on worker threads that persist between calls (a forked child
makes its own). ``make bench`` measures it against a floor (the trial's noise plus one pass over the
neuron arrays per step).

Models are cached per spec, code and options; a :class:`~lsmarm.liquid.LiquidSpec` holds read-only
arrays, so the cache checks that the spec still holds the same array objects (and hashes the arrays
only when they were swapped or made writeable).

Failures: every kernel entry point checks sizes against each other and against overflow, and values
against ``lsm::VALUE_MAX`` (native/lsm.hpp), before it allocates, and raises ValueError (the hostile
callers of ``lsmarm._kernel`` in tests/test_hostile_kernel.py). A trial whose state (v, ie, ii), output or
command becomes NaN or infinite stops with :class:`~lsmarm.backends.protocol.NonFiniteError` naming the
trial (``setups[b] (seed s)``), the liquid, the value and its first step: the loops test the outputs and
commands every step and the state every 64 steps (a vectorised test of the three arrays, no cost
measurable in ``make bench``), and on a finding replay the trial with every step checked. One
:class:`NativeBackend` serves one thread (its trial belongs to the thread that reset it; a second thread's
call raises RuntimeError); separate backends, and the batch class methods, run in parallel.

Damage: ``Damage.synapse_alive`` zeroes weights, ``Damage.neuron_alive`` freezes neurons (never
updated, never spike, filter 0; their recorded ``v`` stays the initial value),
``ClosedLoopTask.column_alive`` drops liquids from the mean (their block of a monolithic state is 0);
nothing is rebuilt.
"""

from __future__ import annotations

import math
import os
import weakref
from typing import Sequence

import numpy as np

from .. import _kernel
from ..encoding import PopulationCode
from ..liquid import LiquidSpec, TrialConstants, constant_ranges, constants_from_draws
from ..params import brian14_times, check_delay_rule, check_semantics, delay_steps
from ..readout import FILTER_TAU_MS, filter_decay
from .hostloop import run_stepwise
from .protocol import (Backend, ClosedLoopResult, ClosedLoopTask, NonFiniteError, TrialResult, TrialSetup,
                       check_ensemble, check_seed, check_setup, real_vector)

SEMANTICS_CODE = {"bee": 0, "exact": 1, "spinnaker": 2}
MODE_CODE = {"single": 0, "parallel": 1, "modular": 1, "serial": 2, "monolithic": 3}
OPTIONS = ("semantics", "delay_rule", "filter_tau", "threads")


# --------------------------------------------------------------------------------------------------
# constants shared with the reference steppers


def step_constants(spec: LiquidSpec, semantics: str | None = None) -> np.ndarray:
    """(6,) float64 per-step constants of ``semantics`` (default ``spec.semantics``) at ``spec.params.dt``.

    bee: [1 - dt/tau_syn_E, 1 - dt/tau_syn_I, dt/cm (mV/nA), dt/tau_m, 0, 0].
    exact: [Pmm, Pme, Pmi, Pmc, Pee, Pii], the exact propagators over dt of the linear LIF with
    exponential currents held piecewise constant: Pmm = exp(-dt/tau_m), Pee = exp(-dt/tau_syn_E),
    Pii = exp(-dt/tau_syn_I), Pmc = (tau_m/cm)(1 - Pmm) (mV/nA), Pme = tau_m tau_syn_E (Pee - Pmm) /
    (cm (tau_syn_E - tau_m)) (mV/nA; dt Pmm / cm when the time constants are equal), Pmi likewise.
    spinnaker: [exp_TC = exp(-dt/tau_m), R = tau_m/cm (mV/nA), init_E, init_I, decay_E, decay_I] with
    decay = exp(-dt/tau_syn) and init = (tau_syn/dt)(1 - decay)."""
    sem = check_semantics(semantics or spec.semantics)
    p = spec.params
    dt, tm, cm, te, ti = float(p.dt), float(p.tau_m), float(p.cm), float(p.tau_syn_E), float(p.tau_syn_I)
    if sem == "bee":
        return np.array([1.0 - dt / te, 1.0 - dt / ti, dt / cm, dt / tm, 0.0, 0.0])
    if sem == "exact":
        pmm = math.exp(-dt / tm)

        def cross(ts):
            ps = math.exp(-dt / ts)
            if ts == tm:
                return dt * pmm / cm
            return tm * ts * (ps - pmm) / (cm * (ts - tm))

        return np.array([pmm, cross(te), cross(ti), tm / cm * (1.0 - pmm), math.exp(-dt / te), math.exp(-dt / ti)])
    de, di = math.exp(-dt / te), math.exp(-dt / ti)
    return np.array([math.exp(-dt / tm), tm / cm, te / dt * (1.0 - de), ti / dt * (1.0 - di), de, di])


def refractory(spec: LiquidSpec, semantics: str | None = None) -> np.ndarray:
    """(N,) refractory periods as the kernel uses them: ms (bee), ticks ceil(tau_refrac/dt) (spinnaker),
    zeros (exact: a one-step hold after each spike, whatever tau_refrac)."""
    sem = check_semantics(semantics or spec.semantics)
    tr = np.asarray(spec.tau_refrac, dtype=np.float64)
    if sem == "bee":
        return tr.copy()
    if sem == "spinnaker":
        return np.ceil(tr / spec.params.dt)
    return np.zeros(spec.n)


def kernel_delay_steps(spec: LiquidSpec, semantics: str | None = None, delay_rule: str | None = None) -> np.ndarray:
    """(S,) int64 transmission delays in steps as the kernel applies them: 0 (bee), ``delay_steps``
    by ``delay_rule`` (exact), at least 1 tick (spinnaker)."""
    sem = check_semantics(semantics or spec.semantics)
    rule = check_delay_rule(delay_rule or spec.delay_rule)
    if sem == "bee":
        return np.zeros(spec.n_synapses, dtype=np.int64)
    d = delay_steps(spec.delay, spec.params.dt, rule)
    if sem == "spinnaker":
        d = np.maximum(d, 1)
    return d.astype(np.int64)


def draw_noise(seed: int, steps: int, n: int, sigma: float = 1.0) -> np.ndarray:
    """(steps, n) noise currents (nA) exactly as the kernel draws them for a trial of ``seed`` with
    noise sigma ``sigma`` nA (``TrialSetup.noise`` with this array gives the same trial)."""
    sigma = float(sigma)
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma={sigma} is out of range; allowed [0, inf) nA")
    return _kernel.lsm_draw_noise(check_seed(seed), int(steps), int(n), sigma)


def draw_resets(seed: int, steps: int, n: int, v_reset: tuple) -> np.ndarray:
    """(steps, n) reset voltages (mV) the ``exact`` semantics draws at every spike from U[lo, hi)
    for a trial of ``seed`` (row k for the spikes of step k); ``v_reset`` = (lo, hi) mV."""
    lo, hi = (float(x) for x in v_reset)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"v_reset={v_reset!r} must be a finite (low, high) pair with low <= high")
    return _kernel.lsm_draw_resets(check_seed(seed), int(steps), int(n), lo, hi)


def floor_ms(n: int = 600, steps: int = 1000, seed: int = 0, repeats: int = 1, threads: int = 1,
             noise_rows: int = 2) -> float:
    """Milliseconds per trial of the benchmark floor of an n-neuron trial: its Gaussian noise, drawn as
    a trial draws it (``noise_rows`` steps at a time: 1 for an open-loop trial, 2 for a closed-loop
    one), plus per step one branch-free pass over the neuron arrays a ``bee`` step reads (v, hold
    count, ie, ii, i_offset, noise, v_reset; tref is taken by neuron type) and writes (v, hold count,
    ie, ii), on the widest instruction
    set; no spikes, delivery, input or readout. ``repeats`` trials run on ``threads`` workers (so
    ``threads=2`` measures what two cores give this work on the machine at the time)."""
    import time

    th = _threads(threads)
    t0 = time.perf_counter()
    _kernel.lsm_floor(int(n), int(steps), check_seed(seed), 1.0, int(repeats), th, int(noise_rows))
    return (time.perf_counter() - t0) * 1e3 / repeats


# --------------------------------------------------------------------------------------------------
# models (cached per spec object and code)

_MODELS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_PROJECTIONS: dict = {}


_SPEC_ARRAYS = ("inhibitory", "pre", "post", "weight", "delay", "U", "D", "F")


def _settings(spec: LiquidSpec) -> tuple:
    """The spec's non-array fields a model is built from."""
    return spec.params, spec.semantics, spec.stp, spec.delay_rule, spec.v_reset_per_spike, spec.refractory


def _fingerprint(spec: LiquidSpec) -> int:
    parts = [getattr(spec, k).tobytes() for k in _SPEC_ARRAYS]
    return hash((tuple(parts), _settings(spec)))


def _unchanged(spec: LiquidSpec, arrays: tuple, settings: tuple) -> bool:
    """``spec`` still holds the read-only array objects and the settings a model was built from (a
    LiquidSpec makes its arrays read-only; a spec whose arrays were swapped or made writeable gets
    the full fingerprint test instead)."""
    for name, a in zip(_SPEC_ARRAYS, arrays):
        b = getattr(spec, name)
        if b is not a or b.flags.writeable:
            return False
    return settings == _settings(spec)


def _projection(spec: LiquidSpec, code: PopulationCode | None):
    if code is None:
        return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), 0
    key = (id(code), spec.inhibitory.tobytes())
    hit = _PROJECTIONS.get(key)
    if hit is None or hit[0] is not code:
        proj = code.projection(spec.inhibitory)
        hit = (code, (np.ascontiguousarray(proj.start, dtype=np.int64), np.ascontiguousarray(proj.post, dtype=np.int64),
                      np.ascontiguousarray(proj.weight, dtype=np.float64), code.n_groups))
        if len(_PROJECTIONS) > 256:
            _PROJECTIONS.clear()
        _PROJECTIONS[key] = hit
    return hit[1]


def _parse_options(spec: LiquidSpec, options: dict) -> tuple:
    unknown = set(options) - set(OPTIONS)
    if unknown:
        raise ValueError(f"unknown option(s) {sorted(unknown)}; allowed: {OPTIONS}")
    sem = check_semantics(options.get("semantics") or spec.semantics)
    rule = check_delay_rule(options.get("delay_rule") or spec.delay_rule)
    tau = float(options.get("filter_tau", FILTER_TAU_MS))
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"filter_tau={tau} is out of range; allowed (0, inf) ms")
    if spec.stp and sem != "exact":
        raise ValueError(f"spec.stp=True is only simulated by the 'exact' semantics, not {sem!r}")
    return sem, rule, tau


def _brian14(spec: LiquidSpec, sem: str) -> dict:
    """The kernel's b14_dt / b14_gap (s) of the "brian1.4" refractoriness (lsmarm.params.brian14_times), {} else."""
    if sem != "exact" or spec.refractory != "brian1.4":
        return {}
    dt_s, gap = brian14_times(spec.params)
    return {"b14_dt": dt_s, "b14_gap": gap}


def _model(spec: LiquidSpec, code: PopulationCode | None, sem: str, rule: str, tau: float):
    if not isinstance(spec, LiquidSpec):
        raise ValueError(f"spec must be a LiquidSpec, got {type(spec).__name__}")
    if code is not None and not isinstance(code, PopulationCode):
        raise ValueError(f"code must be a PopulationCode or None, got {type(code).__name__}")
    per_spec = _MODELS.setdefault(spec, {})
    key = (id(code), sem, rule, tau)
    hit = per_spec.get(key)
    if hit is not None and hit[1] is code and _unchanged(spec, hit[3], hit[4]):
        return hit[2]
    fp = _fingerprint(spec)
    arrays = tuple(getattr(spec, k) for k in _SPEC_ARRAYS)
    settings = _settings(spec)
    if hit is not None and hit[0] == fp and hit[1] is code:
        per_spec[key] = (fp, code, hit[2], arrays, settings)
        return hit[2]
    p = spec.params
    in_start, in_post, in_w, G = _projection(spec, code)
    redraw = bool(spec.v_reset_per_spike) and sem == "exact"
    m = _kernel.LsmModel(
        semantics=SEMANTICS_CODE[sem], constants=step_constants(spec, sem), dt=float(p.dt), v_rest=float(p.v_rest),
        v_thresh=float(p.v_thresh), tref=refractory(spec, sem), inhibitory=spec.inhibitory, pre=spec.pre, post=spec.post,
        weight=spec.weight, delay_steps=kernel_delay_steps(spec, sem, rule), U=spec.U, D=spec.D, F=spec.F,
        stp=bool(spec.stp), reset_redraw=redraw, vr_lo=float(p.v_reset[0]), vr_hi=float(p.v_reset[1]),
        in_start=in_start, in_post=in_post, in_weight=in_w, G=int(G), filter_decay=filter_decay(p.dt, tau),
        **_brian14(spec, sem))
    per_spec[key] = (fp, code, m, arrays, settings)
    return m


# --------------------------------------------------------------------------------------------------
# argument checking


def _mask(a, n: int, name: str) -> np.ndarray | None:
    if a is None:
        return None
    arr = np.asarray(a)
    if arr.dtype != bool:
        raise ValueError(f"{name} must be a bool array, got dtype {arr.dtype}")
    if arr.shape != (n,):
        raise ValueError(f"{name} must be shaped ({n},), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _active(a, G: int, ndim: int, name: str = "active") -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name} must be an integer array of input indices (-1 = silent), got dtype {arr.dtype}")
    if ndim == 1 and arr.shape != (G,):
        raise ValueError(f"{name} must be shaped ({G},), got {arr.shape}")
    if ndim == 2 and (arr.ndim != 2 or arr.shape[1] != G):
        raise ValueError(f"{name} must be shaped (steps, {G}), got {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.int64)


def _drawn_constants(spec: LiquidSpec, seed: int) -> TrialConstants:
    """``trial_constants(spec, np.random.default_rng(seed))``, the same bits, with the uniform draws of
    :func:`lsmarm.liquid.constant_ranges` made by the kernel (numpy's generator objects cost about
    20 us per trial). The drawn rows are finite (the kernel checks the ranges)."""
    ranges = constant_ranges(spec)
    lo = np.array([float(r[0]) for _, r in ranges])
    hi = np.array([float(r[1]) for _, r in ranges])
    d = _kernel.lsm_numpy_uniforms(seed, lo, hi, spec.n)
    return constants_from_draws(spec, {k: d[j] for j, (k, _) in enumerate(ranges)})


def _config(model, spec: LiquidSpec, setup: TrialSetup, sem: str, name: str = "setup"):
    st = check_setup(setup, spec, name)
    n = spec.n
    if st.constants is None:
        c = _drawn_constants(spec, st.seed)
        v_init = c.v_init
        i_off = real_vector(c.i_offset, n, f"{name}.constants.i_offset")
        v_res = real_vector(c.v_reset, n, f"{name}.constants.v_reset")
    else:
        c = st.constants
        v_init = real_vector(c.v_init, n, f"{name}.constants.v_init")
        i_off = real_vector(c.i_offset, n, f"{name}.constants.i_offset")
        v_res = real_vector(c.v_reset, n, f"{name}.constants.v_reset")
    syn_alive = neu_alive = None
    if st.damage is not None:
        syn_alive = _mask(st.damage.synapse_alive, spec.n_synapses, f"{name}.damage.synapse_alive")
        neu_alive = _mask(st.damage.neuron_alive, n, f"{name}.damage.neuron_alive")
    return _kernel.LsmTrialConfig(model, v_init, i_off, v_res, st.seed, st.sigma, st.noise, st.reset_draws,
                                  syn_alive, neu_alive)


def _nonfinite(e, trial: str) -> NonFiniteError:
    """The kernel's NonFiniteError as the protocol's, naming the trial by its setup (``setups[b] (seed s)``)."""
    return NonFiniteError(trial, e.step, e.quantity, e.index, e.value, e.liquid)


def _torque_form(task: ClosedLoopTask, L: int):
    """(plant form, input form) when the task is the chapter-3 torque loop the kernel runs in C++: one liquid in
    ``single`` mode, a plant and input map that describe themselves as ``planar2dof_torque`` and ``reach``
    (``kernel_form()``, lsmarm.robots.planar2dof.TorquePlant and ReachInputMap) over a 6-group code; else None
    (the host path)."""
    pf = getattr(task.plant, "kernel_form", None)
    mf = getattr(task.input_map, "kernel_form", None)
    if L != 1 or task.mode != "single" or pf is None or mf is None or task.code.n_groups != 6:
        return None
    plant, inputs = pf(), mf()
    if plant.get("plant") != "planar2dof_torque" or inputs.get("inputs") != "reach":
        return None
    return plant, inputs


def _trial_name(b: int, trial: Sequence[TrialSetup]) -> str:
    """``setups[b] (seed s)`` (the seeds of the liquids when they differ)."""
    seeds = sorted({st.seed for st in trial}) if trial and all(isinstance(st, TrialSetup) for st in trial) else []
    return f"setups[{b}]" + (f" (seed {', '.join(map(str, seeds))})" if seeds else "")


def _threads(threads) -> int:
    if threads is None:
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # pragma: no cover
            return max(1, os.cpu_count() or 1)
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or int(threads) < 1:
        raise ValueError(f"threads={threads!r} is out of range; allowed an integer >= 1 (None = all cores)")
    return int(threads)


# --------------------------------------------------------------------------------------------------
# the backend


class NativeBackend(Backend):
    """The C++ simulator of one :class:`LiquidSpec` with an input code (see the module docstring).

    options: ``semantics`` (override ``spec.semantics``), ``delay_rule`` (override
    ``spec.delay_rule``: "truncate" | "round"), ``filter_tau`` (ms, default 30), ``threads`` (default
    worker count of the batch class methods; None = all cores)."""

    name = "native"

    def __init__(self, spec: LiquidSpec, code: PopulationCode | None = None, **options):
        super().__init__(spec, code, **options)
        self.semantics, self.delay_rule, self.filter_tau = _parse_options(spec, options)
        self.threads = _threads(options.get("threads"))
        self._model = _model(spec, code, self.semantics, self.delay_rule, self.filter_tau)
        self._trial = _kernel.LsmTrial(self._model)

    @property
    def n_groups(self) -> int:
        """Active input indices per step G (0 without a code)."""
        return self._model.G

    @property
    def steps_done(self) -> int:
        """Steps simulated since the last reset (the next step's index k; its time is k dt)."""
        return self._trial.k

    @property
    def v(self) -> np.ndarray:
        """(N,) membrane voltages (mV) now."""
        return self._trial.v

    def reset(self, setup: TrialSetup) -> None:
        """Start a trial: constants, state, noise source and damage from ``setup``.

        One NativeBackend serves one thread: the trial belongs to the thread that reset it (``step`` and
        ``run`` from another raise RuntimeError), and a call while another thread's call runs raises
        RuntimeError; make one backend per thread (separate backends run in parallel)."""
        self._trial.reset(_config(self._model, self.spec, setup, self.semantics))
        self._name = f"setup (seed {setup.seed})"
        self._ready = True

    def _stopped(self, e) -> NonFiniteError:
        self._ready = False  # a new reset starts the next trial
        return _nonfinite(e, self._name)

    def step(self, active: np.ndarray) -> np.ndarray:
        """Advance one step with the (G,) active input indices (-1 = silent); return (N,) bool spikes.
        A state that becomes NaN or infinite raises :class:`~lsmarm.backends.protocol.NonFiniteError`."""
        self._check_ready()
        a = _active(active, self._model.G, 1)
        try:
            return self._trial.step(a)
        except _kernel.NonFiniteError as e:
            raise self._stopped(e) from None

    def read_filter(self) -> np.ndarray:
        """(N,) membrane-filter read at the time of the last step (zeros before the first step)."""
        return self._trial.read_filter()

    def run(self, active: np.ndarray, record_v: bool = False, filtered: bool = True,
            record_spikes: bool = True) -> TrialResult:
        """A whole open-loop trial of (T, G) active inputs from the current state, in one native call.

        Returns spikes (T, N) bool (None when ``record_spikes`` is False), filtered (T, N) read after
        each step at t = k dt (None unless ``filtered``), v (T, N) mV after each step (if ``record_v``).
        A state that becomes NaN or infinite stops the trial with
        :class:`~lsmarm.backends.protocol.NonFiniteError` naming the first step (the kernel checks every
        64 steps and replays the run to find it)."""
        self._check_ready()
        a = _active(active, self._model.G, 2)
        try:
            spk, v, f = self._trial.run(a, bool(record_spikes), bool(record_v), bool(filtered))
        except _kernel.NonFiniteError as e:
            raise self._stopped(e) from None
        return TrialResult(spikes=spk, filtered=f, v=v)

    # ----- ensembles and batches
    @classmethod
    def closed_loop(cls, specs: Sequence[LiquidSpec], task: ClosedLoopTask, setups: Sequence[TrialSetup],
                    record_outputs: bool = False, record_spikes: bool = False, **options) -> ClosedLoopResult:
        """One closed-loop trial of an ensemble in one native call (see :mod:`lsmarm.backends.protocol`).

        outputs (steps, L, J) per-liquid outputs (rad; (steps, 1, J) for monolithic) when
        ``record_outputs``; spikes: per liquid (steps, N) rasters when ``record_spikes``."""
        options = dict(options)
        options["threads"] = 1
        return cls.batch_closed_loop(specs, task, [list(setups)], record_outputs=record_outputs,
                                     record_spikes=record_spikes, **options)[0]

    @classmethod
    def batch_closed_loop(cls, specs: Sequence[LiquidSpec], task: ClosedLoopTask,
                          setups: Sequence[Sequence[TrialSetup]], threads: int | None = None,
                          record_outputs: bool = False, record_spikes: bool = False,
                          **options) -> list[ClosedLoopResult]:
        """Many closed-loop trials of one ensemble and task: ``setups[b]`` holds trial b's TrialSetup
        per liquid. The Baxter joint-position loop (``task.joint_position``) runs in C++ on ``threads``
        workers (None = all cores) with the GIL released; every trial is independent, so the results
        do not depend on ``threads``. Any other plant or input map runs step by step through the host
        path (:func:`lsmarm.backends.hostloop.run_stepwise`), one trial after another."""
        specs = check_ensemble(specs, task)
        opts = dict(options)
        th = _threads(threads if threads is not None else opts.pop("threads", None))
        opts.pop("threads", None)
        setups = [list(t) for t in setups]
        L = len(specs)
        for b, trial in enumerate(setups):
            if len(trial) != L:
                raise ValueError(f"setups[{b}] must hold one TrialSetup per liquid ({L}), got {len(trial)}")
        torque = _torque_form(task, L)
        if torque is not None:
            return cls._torque_loop(specs[0], task, torque, [t[0] for t in setups], th, record_outputs, record_spikes,
                                    opts)
        if not task.joint_position:
            return [run_stepwise(cls, specs, task, trial, record_outputs=record_outputs, record_spikes=record_spikes,
                                 threads=1, trial_name=_trial_name(b, trial), **opts)
                    for b, trial in enumerate(setups)]
        checked = task.check(specs)
        code = task.code
        models = []
        for s in specs:
            sem, rule, tau = _parse_options(s, opts)
            models.append((_model(s, code, sem, rule, tau), sem))
        M = code.group_size
        grid = code.grid_table()
        if grid.shape != (code.n_groups, M):
            raise ValueError(f"every group of the code must have {M} grid points")
        coefs = [np.ascontiguousarray(c) for c, _ in checked.readouts]
        icpts = [i for _, i in checked.readouts]
        cfgs = []
        for b, trial in enumerate(setups):
            cfgs.append([_config(m, s, st, sem, f"setups[{b}][{li}]")
                         for li, ((m, sem), s, st) in enumerate(zip(models, specs, trial))])
        try:
            command, outputs, spikes = _kernel.lsm_closed_loop(
                [m for m, _ in models], MODE_CODE[task.mode], grid, coefs, np.array(icpts), checked.bias, checked.span,
                checked.start, checked.steps, checked.alive, cfgs, th, bool(record_outputs), bool(record_spikes))
        except _kernel.NonFiniteError as e:
            raise _nonfinite(e, _trial_name(e.trial, setups[e.trial])) from None
        return [ClosedLoopResult(command=command[b], outputs=None if outputs is None else outputs[b],
                                 spikes=None if spikes[b] is None else list(spikes[b]))
                for b in range(len(cfgs))]

    @classmethod
    def _torque_loop(cls, spec: LiquidSpec, task: ClosedLoopTask, form: tuple, setups: list, threads: int,
                     record_outputs: bool, record_spikes: bool, opts: dict) -> list[ClosedLoopResult]:
        """The chapter-3 torque loop in C++ (``_kernel.lsm_torque_loop``, :func:`_torque_form`); outputs (steps, 1,
        2) are the commands (mode single)."""
        plant, inputs = form
        checked = task.check([spec])
        code = task.code
        sem, rule, tau = _parse_options(spec, opts)
        model = _model(spec, code, sem, rule, tau)
        grid = code.grid_table()
        coef, icpt = checked.readouts[0]
        cfgs = [_config(model, spec, st, sem, f"setups[{b}][0]") for b, st in enumerate(setups)]
        try:
            command, states, spikes = _kernel.lsm_torque_loop(
                model, cfgs, grid, np.ascontiguousarray(coef), np.asarray(icpt, dtype=np.float64), checked.bias,
                checked.span, checked.start, checked.steps, plant["q0"], plant["qd0"],
                np.ascontiguousarray(inputs["targets"], dtype=np.float64), int(inputs["delay"]), int(plant["substeps"]),
                float(plant["h"]), plant["arm"], threads, bool(record_spikes))
        except _kernel.NonFiniteError as e:
            raise _nonfinite(e, _trial_name(e.trial, [[st] for st in setups][e.trial])) from None
        return [ClosedLoopResult(command=command[b], outputs=command[b][1:, None, :].copy() if record_outputs else None,
                                 spikes=None if spikes[b] is None else [spikes[b]], state=states[b])
                for b in range(len(cfgs))]

    @classmethod
    def batch_open_loop(cls, specs: LiquidSpec | Sequence[LiquidSpec], code: PopulationCode | None,
                        setups: Sequence[TrialSetup], actives, threads: int | None = None,
                        record_spikes: bool = False, filtered: bool = True, record_v: bool = False,
                        out: np.ndarray | None = None, **options) -> list[TrialResult]:
        """Many open-loop (teacher-forced) trials in one native call, e.g. a readout's training data.

        specs: one LiquidSpec for every trial or one per trial. setups: one TrialSetup per trial.
        actives: (B, T, G) or a list of (T_b, G) input indices. out: optional C-contiguous float64
        (B, T, N) array the filtered states are written into (then ``TrialResult.filtered`` are its
        rows). Runs on ``threads`` C++ workers (None = all cores); results do not depend on it."""
        setups = list(setups)
        B = len(setups)
        spec_list = [specs] * B if isinstance(specs, LiquidSpec) else list(specs)
        if len(spec_list) != B:
            raise ValueError(f"specs must be one LiquidSpec or one per setup ({B}), got {len(spec_list)}")
        opts = dict(options)
        th = _threads(threads if threads is not None else opts.pop("threads", None))
        opts.pop("threads", None)
        if isinstance(actives, np.ndarray) and actives.ndim == 3:
            act_list = list(actives)
        else:
            act_list = list(actives)
        if len(act_list) != B:
            raise ValueError(f"actives must hold one (T, G) array per setup ({B}), got {len(act_list)}")
        models, cfgs, acts = [], [], []
        for b, (s, st, a) in enumerate(zip(spec_list, setups, act_list)):
            sem, rule, tau = _parse_options(s, opts)
            m = _model(s, code, sem, rule, tau)
            a = _active(a, m.G, 2, f"actives[{b}]")
            models.append(m)
            cfgs.append(_config(m, s, st, sem, f"setups[{b}]"))
            acts.append(a)
        if out is not None:
            if (not isinstance(out, np.ndarray) or out.dtype != np.float64 or not out.flags.c_contiguous
                    or not out.flags.writeable):
                raise ValueError("out must be a writeable C-contiguous float64 array")
            if out.ndim != 3 or out.shape[0] != B:
                raise ValueError(f"out must be shaped ({B}, T, N), got {out.shape}")
            for b, (s, a) in enumerate(zip(spec_list, acts)):
                if out.shape[1:] != (a.shape[0], s.n):
                    raise ValueError(f"out[{b}] must be shaped {(a.shape[0], s.n)}, got {out.shape[1:]}")
        try:
            spk, vv, ff = _kernel.lsm_batch_open_loop(models, cfgs, acts, th, bool(record_spikes), bool(record_v),
                                                      bool(filtered) and out is None, out)
        except _kernel.NonFiniteError as e:
            raise _nonfinite(e, _trial_name(e.trial, [setups[e.trial]])) from None
        res = []
        for b in range(B):
            f = out[b] if out is not None else ff[b]
            res.append(TrialResult(spikes=spk[b], filtered=f, v=vv[b]))
        return res


__all__ = ["NativeBackend", "draw_noise", "draw_resets", "floor_ms", "kernel_delay_steps",
           "refractory", "step_constants", "check_seed", "OPTIONS"]
