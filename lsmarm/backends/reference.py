"""The numpy reference simulator (backend ``reference``): slow, readable steppers of the step
semantics of :mod:`lsmarm.params`, the references the native kernel (and other backends) are checked
against, spike for spike and bit for bit (as Nengo keeps a reference simulator beside its fast ones).

Their per-step constants are written here from each semantics' own definitions (Bee's forward-Euler
step, the exact propagators of the linear LIF, sPyNNaker's IF_curr_exp definitions;
:func:`semantics_constants`), never imported from the kernel's module, so that a wrong constant there
is caught by the kernel-against-reference tests; the order of operations is :mod:`lsmarm.params`'s.
No step of the network calls the kernel.

Randomness is always supplied: ``noise`` (steps, N) nA and, for the ``exact`` semantics with a reset
redrawn at every spike, ``reset_draws`` (steps, N) mV (row k is used in step k; past the end the last
row repeats). :func:`lsmarm.backends.native.draw_noise` / ``draw_resets`` give the kernel's own draws.

API:
- ``ReferenceStepper(spec, code, constants, noise, semantics=None, damage=None, reset_draws=None,
  delay_rule=None)`` with ``.step(active) -> (N,) bool spikes`` and the state ``.v``, ``.ie``, ``.ii``.
- ``step_trial(spec, code, active, constants, noise, ...) -> (spikes (T, N) bool, v (T, N) mV)``.
- ``closed_loop_reference(specs, task, constants, noises, ...) -> (command, outputs, spikes)``: the
  protocol's Baxter closed loop with :class:`lsmarm.encoding.PopulationCode` encoding,
  :class:`lsmarm.readout.MembraneFilter` and numpy readouts, written out on its own (not through
  :class:`~lsmarm.backends.hostloop.HostLoop`, which it checks).
- :class:`ReferenceBackend`: the steppers behind the backend protocol. Where a setup supplies no
  noise (or reset draws) it takes the native kernel's counter-based draws for the trial's seed
  (:func:`lsmarm.backends.native.draw_noise`), so ``reference`` and ``native`` give the same trial
  for the same seed; its closed loop is the generic host path (any plant).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..encoding import PopulationCode
from ..liquid import Damage, LiquidSpec, TrialConstants, trial_constants
from ..readout import FILTER_TAU_MS, MembraneFilter
from .hostloop import run_stepwise
from ..params import brian14_times, check_delay_rule, check_semantics, delay_steps
from .native import draw_noise, draw_resets
from .protocol import Backend, ClosedLoopResult, ClosedLoopTask, TrialResult, TrialSetup, check_ensemble, check_setup


def semantics_constants(spec: LiquidSpec, semantics: str | None = None) -> np.ndarray:
    """(6,) per-step constants of ``semantics`` at ``spec.params.dt``, from the definitions:

    - bee (BEE.c's forward Euler: ``x += -x/tau*dt``, ``v += (I/cm + (v_rest - v)/tau_m)*dt``): the
      current decay factors 1 - dt/tau_syn_E and 1 - dt/tau_syn_I, and the gains dt/cm, dt/tau_m;
    - exact (the linear system dv/dt = (v_rest - v)/tau_m + (ie + ii + I)/cm, die/dt = -ie/tau_syn_E,
      dii/dt = -ii/tau_syn_I over one step with I held): v - v_rest decays by P_mm = exp(-dt/tau_m); a
      held current I adds I tau_m/cm (1 - P_mm); a synaptic current x(0) adds x(0) times
      integral_0^dt exp(-(dt - s)/tau_m) exp(-s/tau_s) ds / cm = x(0) tau_m tau_s (exp(-dt/tau_s) -
      exp(-dt/tau_m)) / (cm (tau_s - tau_m)) (dt exp(-dt/tau_m) / cm when tau_s = tau_m), and the
      currents decay by exp(-dt/tau_s);
    - spinnaker (sPyNNaker 7.4.1's IF_curr_exp: neuron_model_lif_impl.h ``exp_TC = exp(-dt/tau_m)``,
      ``R = tau_m/cm``; synapse_types_exponential_impl.h ``decay = exp(-dt/tau)``, ``init = tau/dt
      (1 - decay)``): [exp_TC, R, init_E, init_I, decay_E, decay_I]."""
    sem = check_semantics(semantics or spec.semantics)
    p = spec.params
    dt, tau_m, c_m = float(p.dt), float(p.tau_m), float(p.cm)
    tau_e, tau_i = float(p.tau_syn_E), float(p.tau_syn_I)
    if sem == "bee":
        return np.array([1.0 - dt / tau_e, 1.0 - dt / tau_i, dt / c_m, dt / tau_m, 0.0, 0.0])
    p_mm = math.exp(-dt / tau_m)
    decay_e, decay_i = math.exp(-dt / tau_e), math.exp(-dt / tau_i)
    if sem == "exact":
        def through(tau_s: float, decay_s: float) -> float:
            if tau_s == tau_m:
                return dt * p_mm / c_m
            return tau_m * tau_s * (decay_s - p_mm) / (c_m * (tau_s - tau_m))

        return np.array([p_mm, through(tau_e, decay_e), through(tau_i, decay_i), tau_m / c_m * (1.0 - p_mm),
                         decay_e, decay_i])
    return np.array([p_mm, tau_m / c_m, tau_e / dt * (1.0 - decay_e), tau_i / dt * (1.0 - decay_i), decay_e, decay_i])


def refractory_periods(spec: LiquidSpec, semantics: str | None = None) -> np.ndarray:
    """(N,) refractory periods as each semantics counts them: ms (bee, the timer of BEE.c), ticks
    ceil(tau_refrac/dt) (sPyNNaker's ``T_refract``), zeros (exact: the one-step hold after a spike)."""
    sem = check_semantics(semantics or spec.semantics)
    tref = np.array(spec.tau_refrac, dtype=np.float64)
    if sem == "bee":
        return tref
    if sem == "spinnaker":
        return np.ceil(tref / float(spec.params.dt))
    return np.zeros(spec.n)


def transmission_delays(spec: LiquidSpec, semantics: str | None = None, delay_rule: str | None = None) -> np.ndarray:
    """(S,) delays in steps: none in Bee; the spec's delays by ``delay_rule`` (exact); and at least one
    tick on SpiNNaker (a spike reaches its target's ring buffer the next tick at the earliest)."""
    sem = check_semantics(semantics or spec.semantics)
    if sem == "bee":
        return np.zeros(spec.n_synapses, dtype=np.int64)
    d = delay_steps(spec.delay, float(spec.params.dt), check_delay_rule(delay_rule or spec.delay_rule))
    return np.maximum(d, 1) if sem == "spinnaker" else d


class ReferenceStepper:
    """One trial of ``spec`` stepped in numpy (see the module docstring)."""

    def __init__(self, spec: LiquidSpec, code: PopulationCode | None, constants: TrialConstants,
                 noise: np.ndarray, semantics: str | None = None, damage: Damage | None = None,
                 reset_draws: np.ndarray | None = None, delay_rule: str | None = None):
        self.spec = spec
        self.sem = semantics or spec.semantics
        p = spec.params
        n = spec.n
        self.n = n
        self.c = semantics_constants(spec, self.sem)
        self.tref = refractory_periods(spec, self.sem)
        self.dt, self.v_rest, self.v_thresh = float(p.dt), float(p.v_rest), float(p.v_thresh)
        self.v = np.array(constants.v_init, dtype=np.float64)
        self.i_offset = np.array(constants.i_offset, dtype=np.float64)
        self.v_reset = np.array(constants.v_reset, dtype=np.float64)
        self.ie = np.zeros(n)
        self.ii = np.zeros(n)
        self.timer = np.zeros(n)
        self.b14 = self.sem == "exact" and spec.refractory == "brian1.4"
        if self.b14:  # the next allowed spike time (s), Brian 1.4's -1 at the start
            self.b14_dt, self.b14_gap = brian14_times(p)
            self.next_allowed = np.full(n, -1.0)
        self.noise = np.asarray(noise, dtype=np.float64)
        if self.noise.ndim != 2 or self.noise.shape[1] != n:
            raise ValueError(f"noise must be shaped (steps, {n})")
        self.redraw = bool(spec.v_reset_per_spike) and self.sem == "exact"
        self.reset_draws = None if reset_draws is None else np.asarray(reset_draws, dtype=np.float64)
        if self.redraw and self.reset_draws is None:
            raise ValueError("this spec redraws v_reset at every spike: supply reset_draws (steps, N) mV")
        self.alive = np.ones(n, dtype=bool)
        w = spec.weight.copy()
        if damage is not None:
            if damage.neuron_alive is not None:
                self.alive = np.asarray(damage.neuron_alive, dtype=bool).copy()
            if damage.synapse_alive is not None:
                w = np.where(np.asarray(damage.synapse_alive, dtype=bool), w, 0.0)
        # synapses in delivery order: ascending pre, then spec order
        self.order = np.argsort(spec.pre, kind="stable")
        self.pre = spec.pre[self.order]
        self.post = spec.post[self.order]
        self.w = w[self.order]
        self.delay = transmission_delays(spec, self.sem, delay_rule)[self.order]
        self.from_inh = spec.inhibitory[self.pre]
        self.stp = bool(spec.stp) and self.sem == "exact"
        if self.stp:
            self.U = spec.U[self.order]
            self.D = spec.D[self.order]
            self.F = spec.F[self.order]
            self.u = self.U.copy()
            self.x = np.ones(self.n_syn)
            self.t_last = np.full(self.n_syn, -np.inf)
        self.dmax = int(self.delay.max()) if self.n_syn else 0
        self.history: list[np.ndarray] = []  # spike masks of past steps (exact, spinnaker)
        self.prev = np.zeros(n, dtype=bool)  # bee: the previous step's spikes
        if self.sem == "spinnaker":
            self.ring_e = np.zeros((self.dmax + 2, n))
            self.ring_i = np.zeros((self.dmax + 2, n))
        self.proj = code.projection(spec.inhibitory) if code is not None else None
        self.G = code.n_groups if code is not None else 0
        self.k = 0

    @property
    def n_syn(self) -> int:
        return int(self.pre.shape[0])

    def _row(self, arr: np.ndarray) -> np.ndarray:
        return arr[min(self.k, arr.shape[0] - 1)]

    def _input(self, active: np.ndarray, target: np.ndarray) -> None:
        """Add the projection weights of this step's active inputs (group order) to ``target``."""
        if self.proj is None:
            return
        for a in np.asarray(active, dtype=np.int64).reshape(-1):
            if a >= 0:
                s = slice(self.proj.start[a], self.proj.start[a + 1])
                np.add.at(target, self.proj.post[s], self.proj.weight[s])

    def _deliver_static(self, sel: np.ndarray, ie: np.ndarray, ii: np.ndarray) -> None:
        """Add w for the selected synapses (in delivery order) to ie (E pre) or ii (I pre)."""
        e = sel & ~self.from_inh
        i = sel & self.from_inh
        np.add.at(ie, self.post[e], self.w[e])
        np.add.at(ii, self.post[i], self.w[i])

    def _deliver_stp(self, sel: np.ndarray, tnow: float) -> None:
        """Tsodyks-Markram at delivery, one synapse after the other (Python floats = IEEE doubles)."""
        for s in np.nonzero(sel)[0]:
            dtl = tnow - self.t_last[s]
            U = float(self.U[s])
            ef = math.exp(-dtl / self.F[s]) if self.F[s] > 0 else 0.0
            ed = math.exp(-dtl / self.D[s]) if self.D[s] > 0 else 0.0
            u = U + (float(self.u[s]) - U) * ef
            x = 1.0 + (float(self.x[s]) - 1.0) * ed
            tgt = self.ii if self.from_inh[s] else self.ie
            tgt[self.post[s]] = tgt[self.post[s]] + float(self.w[s]) * u * x
            x = x * (1.0 - u)
            u = u + U * (1.0 - u)
            self.u[s], self.x[s], self.t_last[s] = u, x, tnow

    def step(self, active) -> np.ndarray:
        """One step with the (G,) active input indices (-1 = silent); returns (N,) bool spikes."""
        nz = self._row(self.noise)
        if self.sem == "bee":
            spk = self._step_bee(active, nz)
        elif self.sem == "exact":
            spk = self._step_exact(active, nz)
        else:
            spk = self._step_spinnaker(active, nz)
        self.k += 1
        return spk

    def _step_bee(self, active, nz):
        c = self.c
        self.ie = self.ie * c[0]
        self.ii = self.ii * c[1]
        self._deliver_static(self.prev[self.pre], self.ie, self.ii)
        self._input(active, self.ie)
        al = self.alive
        v0, t0 = self.v, self.timer
        spk = al & (v0 >= self.v_thresh)
        v = np.where(spk, self.v_reset, v0)
        t = np.where(spk, self.tref, t0)
        vn = v + ((self.ie + self.ii + self.i_offset + nz) * c[2] + (self.v_rest - v) * c[3])
        vv = np.where(t > 0.0, self.v_reset, vn)
        vv = np.where(vv < -self.v_thresh, -self.v_thresh, vv)
        vv = np.where(vv > self.v_thresh, self.v_thresh, vv)
        self.v = np.where(al, vv, v0)
        self.timer = np.where(al, np.where(t > 0.0, t, 0.0) - self.dt, t0)
        self.prev = spk
        return spk

    def _step_exact(self, active, nz):
        c = self.c
        al = self.alive
        if self.b14:
            return self._step_brian14(active, nz)
        held = self.timer > 0.0
        vn = (self.v_rest + (self.v - self.v_rest) * c[0] + self.ie * c[1] + self.ii * c[2]
              + (self.i_offset + nz) * c[3])
        v = np.where(held | ~al, self.v, vn)
        spk = ~held & al & (v > self.v_thresh)
        self.v = v
        self.timer = np.where(al, 0.0, self.timer)
        self.ie = np.where(al, self.ie * c[4], self.ie)
        self.ii = np.where(al, self.ii * c[5], self.ii)
        self._deliver_exact(spk, active)
        if self.redraw:
            self.v = np.where(spk, self._row(self.reset_draws), self.v)
        else:
            self.v = np.where(spk, self.v_reset, self.v)
        self.timer = np.where(spk, 1.0, self.timer)
        return spk

    def _deliver_exact(self, spk, active):
        """The exact semantics' synapse slot: the spikes of step k - d for d = dmax .. 0, then the input."""
        self.history.append(spk)
        tnow = self.k * self.dt
        for d in range(self.dmax, -1, -1):
            src = self.k - d
            if src < 0:
                continue
            sel = self.history[src][self.pre] & (self.delay == d)
            if self.stp:
                self._deliver_stp(sel, tnow)
            else:
                self._deliver_static(sel, self.ie, self.ii)
        self._input(active, self.ie)

    def _step_brian14(self, active, nz):
        """The exact semantics with the "brian1.4" refractoriness (lsmarm.params): no hold, Brian 1.4's
        next-allowed-spike-time test, one reset value per step."""
        c = self.c
        al = self.alive
        vn = (self.v_rest + (self.v - self.v_rest) * c[0] + self.ie * c[1] + self.ii * c[2]
              + (self.i_offset + nz) * c[3])
        self.v = np.where(al, vn, self.v)
        ts = float(self.k) * self.b14_dt
        spk = al & (self.v > self.v_thresh) & (self.next_allowed <= ts)
        self.next_allowed = np.where(spk, ts + self.b14_gap, self.next_allowed)
        self.ie = np.where(al, self.ie * c[4], self.ie)
        self.ii = np.where(al, self.ii * c[5], self.ii)
        self._deliver_exact(spk, active)
        if self.redraw:
            self.v = np.where(spk, self._row(self.reset_draws)[0], self.v)
        else:
            self.v = np.where(spk, self.v_reset, self.v)
        return spk

    def _step_spinnaker(self, active, nz):
        c = self.c
        R = self.ring_e.shape[0]
        slot = self.k % R
        al = self.alive
        e0, h0 = self.ie, self.ii
        e = e0 + self.ring_e[slot] * c[2]
        h = h0 + self.ring_i[slot] * c[3]
        self.ring_e[slot] = 0.0
        self.ring_i[slot] = 0.0
        I = e + h + self.i_offset + nz
        alpha = I * c[1] + self.v_rest
        vn = alpha - c[0] * (alpha - self.v)
        held = self.timer > 0.0
        v = np.where(held, self.v, vn)
        t = np.where(held, self.timer - 1.0, self.timer)
        spk = al & (v >= self.v_thresh)
        v = np.where(spk, self.v_reset, v)
        t = np.where(spk, self.tref, t)
        self.v = np.where(al, v, self.v)
        self.timer = np.where(al, t, self.timer)
        self.ie = np.where(al, e * c[4], e0)
        self.ii = np.where(al, h * c[5], h0)
        sel = spk[self.pre]
        for d in range(1, self.dmax + 1):
            sd = sel & (self.delay == d)
            tgt = (self.k + d) % R
            self._deliver_static(sd, self.ring_e[tgt], self.ring_i[tgt])
        self._input(active, self.ring_e[(self.k + 1) % R])
        return spk


def step_trial(spec: LiquidSpec, code: PopulationCode | None, active: np.ndarray, constants: TrialConstants,
               noise: np.ndarray, semantics: str | None = None, damage: Damage | None = None,
               reset_draws: np.ndarray | None = None, delay_rule: str | None = None):
    """A whole open-loop trial: (T, G) active inputs -> (spikes (T, N) bool, v (T, N) mV after each step)."""
    st = ReferenceStepper(spec, code, constants, noise, semantics, damage, reset_draws, delay_rule)
    active = np.atleast_2d(np.asarray(active, dtype=np.int64))
    T = active.shape[0]
    spikes = np.zeros((T, spec.n), dtype=bool)
    v = np.zeros((T, spec.n))
    for k in range(T):
        spikes[k] = st.step(active[k])
        v[k] = st.v
    return spikes, v


def closed_loop_reference(specs: Sequence[LiquidSpec], task: ClosedLoopTask, constants: Sequence[TrialConstants],
                          noises: Sequence[np.ndarray], reset_draws: Sequence[np.ndarray] | None = None,
                          damages: Sequence[Damage | None] | None = None, semantics: str | None = None):
    """The protocol's closed loop in numpy. Returns (command (steps+1, J), outputs (steps, L or 1, J),
    spikes: per liquid (steps, N))."""
    L = len(specs)
    mode = task.mode
    code = task.code
    steppers = [ReferenceStepper(s, code, c, nz, semantics, None if damages is None else damages[i],
                                 None if reset_draws is None else reset_draws[i])
                for i, (s, c, nz) in enumerate(zip(specs, constants, noises))]
    filters = [MembraneFilter(s.n, dt=s.params.dt, tau=FILTER_TAU_MS) for s in specs]
    bias = np.asarray(task.bias, dtype=np.float64)
    span = np.asarray(task.range_, dtype=np.float64)
    alive = np.ones(L, dtype=bool) if task.column_alive is None else np.asarray(task.column_alive, dtype=bool)
    steps = int(task.steps)
    J = bias.shape[0]
    command = np.zeros((steps + 1, J))
    command[0] = task.start
    n_out = 1 if mode == "monolithic" else L
    outputs = np.zeros((steps, n_out, J))
    rasters = [np.zeros((steps, s.n), dtype=bool) for s in specs]
    feedback = np.tile(np.asarray(task.start, dtype=np.float64), (L, 1))
    for k in range(steps):
        states = []
        for li in range(L):
            active = code.indices(((feedback[li] - bias) / span)[None, :])[0]
            spk = steppers[li].step(active)
            rasters[li][k] = spk
            states.append(filters[li].update(spk))
        if mode == "monolithic":
            x = np.concatenate([s if a else np.zeros_like(s) for s, a in zip(states, alive)])
            coef, icpt = task.readouts[0]
            out = bias + (np.asarray(coef) @ x + np.asarray(icpt)) * span
            outputs[k, 0] = out
            cmd = out
            feedback = np.tile(out, (L, 1))
        else:
            outs = np.stack([bias + (np.asarray(c) @ s + np.asarray(b)) * span
                             for (c, b), s in zip(task.readouts, states)])
            outputs[k] = outs
            cmd = outs[alive].mean(axis=0)
            feedback = np.tile(cmd, (L, 1)) if mode in ("parallel", "modular") else outs.copy()
        command[k + 1] = cmd
    return command, outputs, rasters


OPTIONS = ("semantics", "delay_rule", "filter_tau", "threads")


class ReferenceBackend(Backend):
    """The numpy steppers behind the protocol (see the module docstring). options: ``semantics``,
    ``delay_rule`` (overrides of the spec's), ``filter_tau`` (ms), ``threads`` (accepted, unused)."""

    name = "reference"

    def __init__(self, spec: LiquidSpec, code: PopulationCode | None = None, **options):
        unknown = set(options) - set(OPTIONS)
        if unknown:
            raise ValueError(f"unknown option(s) {sorted(unknown)}; allowed: {OPTIONS}")
        super().__init__(spec, code, **options)
        self.semantics = options.get("semantics") or spec.semantics
        self.delay_rule = options.get("delay_rule")
        self.filter_tau = float(options.get("filter_tau", FILTER_TAU_MS))
        if spec.stp and self.semantics != "exact":
            raise ValueError(f"spec.stp=True is only simulated by the 'exact' semantics, not {self.semantics!r}")
        self._stepper = None

    def reset(self, setup: TrialSetup) -> None:
        spec = self.spec
        st = check_setup(setup, spec)
        c = st.constants if st.constants is not None else trial_constants(spec, np.random.default_rng(st.seed))
        self._seed, self._sigma = st.seed, st.sigma
        self._own_noise = st.noise is None
        noise = st.noise if st.noise is not None else draw_noise(st.seed, 64, spec.n, st.sigma)
        redraw = bool(spec.v_reset_per_spike) and self.semantics == "exact"
        self._own_resets = redraw and st.reset_draws is None
        resets = st.reset_draws
        if self._own_resets:
            resets = draw_resets(st.seed, 64, spec.n, spec.params.v_reset)
        self._stepper = ReferenceStepper(spec, self.code, c, noise, self.semantics, st.damage, resets, self.delay_rule)
        self._filter = MembraneFilter(spec.n, dt=spec.params.dt, tau=self.filter_tau)
        self._ready = True

    def _extend(self) -> None:
        """Grow the kernel-drawn noise / reset rows so that row k exists (the draws are a pure function
        of (seed, step, neuron), so a longer draw starts with the same rows)."""
        s = self._stepper
        if self._own_noise and s.k >= s.noise.shape[0]:
            s.noise = draw_noise(self._seed, 2 * s.noise.shape[0], self.spec.n, self._sigma)
        if self._own_resets and s.k >= s.reset_draws.shape[0]:
            s.reset_draws = draw_resets(self._seed, 2 * s.reset_draws.shape[0], self.spec.n, self.spec.params.v_reset)

    def step(self, active: np.ndarray) -> np.ndarray:
        self._check_ready()
        G = self.code.n_groups if self.code is not None else 0
        a = np.asarray(active)
        if a.dtype == bool or not np.issubdtype(a.dtype, np.integer) or a.shape != (G,):
            raise ValueError(f"active must be a ({G},) integer array of input indices, got {a.dtype} {a.shape}")
        self._extend()
        spk = self._stepper.step(a)
        self._filter.update(spk)
        return spk

    def read_filter(self) -> np.ndarray:
        self._check_ready()
        return self._filter.read()

    @property
    def v(self) -> np.ndarray:
        """(N,) membrane voltages (mV) now."""
        return self._stepper.v.copy()

    def run(self, active: np.ndarray, record_v: bool = False, filtered: bool = True) -> TrialResult:
        self._check_ready()
        a = np.asarray(active)
        T = a.shape[0] if a.ndim == 2 else 0
        N = self.spec.n
        spikes = np.zeros((T, N), dtype=bool)
        filt = np.zeros((T, N)) if filtered else None
        v = np.zeros((T, N)) if record_v else None
        for k in range(T):
            spikes[k] = self.step(a[k])
            if filtered:
                filt[k] = self._filter.x
            if record_v:
                v[k] = self._stepper.v
        return TrialResult(spikes=spikes, filtered=filt, v=v)

    @classmethod
    def closed_loop(cls, specs: Sequence[LiquidSpec], task: ClosedLoopTask, setups: Sequence[TrialSetup],
                    record_outputs: bool = False, record_spikes: bool = False, **options) -> ClosedLoopResult:
        """Any closed loop, through the generic host path."""
        specs = check_ensemble(specs, task)
        return run_stepwise(cls, specs, task, setups, record_outputs, record_spikes, **options)
