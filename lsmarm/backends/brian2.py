"""Brian2 reference backend: the readable simulator every faster backend is checked against.

Builds any :class:`~lsmarm.liquid.LiquidSpec` in Brian2's runtime mode (the ``cython`` target when a
compiler works, ``numpy`` otherwise; :attr:`Brian2Backend.target` says which), with the step
semantics of :mod:`lsmarm.params` made explicit by Brian2's schedule. Units inside Brian2 are SI
(V, A, F, s); the protocol's arrays are in mV, nA, nF, ms as everywhere else.

A Brian2 time step has the slots ``start, groups, thresholds, synapses, resets, end`` (each with
``before_``/``after_`` variants); objects in a slot run by ``order``, then by name. Every liquid of an
ensemble is one block of a single ``NeuronGroup`` (so one compiled code serves any number of liquids).

``"bee"`` (``method='euler'``), Brian step k = Bee step k, line by line (Bee's step as in github
ricardodeazambuja/Bee, BEE/src/BEE.c, and :mod:`lsmarm.params`)::

    slot / order              object                         Bee line
    start          0  liquid thresholder  v >= v_thresh     4. spike check on v as step k-1 left it
    start          1  liquid resetter     v = v_reset_i;    4. reset, timer = tau_refrac
                                          timer = tau_refrac
    start          2  run_regularly       ie += -ie/tau_syn_E*dt;  1. forward-Euler current decay
                                          ii += -ii/tau_syn_I*dt
    thresholds     0  input thresholder   fire (flags set at the end of step k-1)
    synapses       0  recurrent Synapses, delay = 1 step: ie/ii += w for the spikes of step k-1
                                                            2. delivery one step later
    synapses       1  input Synapses, delay 0: ie += w     3. this step's external input
    after_synapses 0  run_regularly       i_noise = sigma randn()  or  noise_ta(t, i)
                                                            4. the noise draw
    after_synapses 1  state updater, euler: dv/dt = [timer <= 0] [alive] ((ie + ii + i_offset
                      + i_noise)/c_m + (v_rest - v)/tau_m)  4. if timer > 0 v stays v_reset_i,
                                                               else v += (...) dt
    after_synapses 2  run_regularly       v = clip(v, -v_thresh, v_thresh);
                                          timer = clip(timer, 0, inf) - dt   4. clamp, timer
    end            0  network_operation   read step k's spikes, filter, readout, set the next inputs

The hold needs the explicit timer: Brian's own refractoriness holds nothing at dt = 2 ms (Brian2's
``not_refractory = timestep(t - lastspike, dt) >= timestep(refractory, dt)``, brian2/groups/neurongroup.py).
The step's order, written once for every backend, is :mod:`lsmarm.params`'s; the table above says
which Brian2 object carries each of its lines.

``"exact"`` (``method='exact'``), the chapter-3 Brian 1.4 rules made explicit (thesis
section 3.2.3; Brian 1.4.4's brian/stateupdater.py LinearStateUpdater, brian/reset.py StringReset and
brian/synapses/synapticvariable.py, delays stored as int(delay/dt); the author's IJCNN2017
simulation_2DoF_Arm_md.py)::

    start          0  run_regularly       i_noise = sigma randn()  or  noise_ta(t, i)
    start          1  run_regularly       v_next = lo + (hi - lo) rand()  or  reset_ta(t, i)
                                          (only with a reset redrawn at every spike)
    groups         0  state updater, exact over dt with the currents piecewise constant; v is held
                      (unless refractory) while timer > 0 or the neuron is dead
    after_groups   0  run_regularly       timer = clip(timer - dt, 0, inf)
    thresholds     0  liquid thresholder  v > v_thresh (and not held)
    thresholds     0  input thresholder   fire
    synapses       0  recurrent Synapses, delays of ``spec.delay_steps()`` whole steps (0 steps: the
                      spike changes v from the next step), Tsodyks-Markram on_pre when ``spec.stp``
    synapses       1  input Synapses, delay 0
    resets         0  liquid resetter     v = v_next; timer = dt   (one-step hold)
    end            0  network_operation

Brian2's exact solution of the linear system is the propagator form of :mod:`lsmarm.params`; the
queue of the recurrent Synapses holds the spikes of step ``k - d`` in the push order ``d = dmax .. 0``.

Tsodyks-Markram (thesis Listing 2.1 and Table 2.2 in Brian2 syntax; the author's IJCNN2017
lsm_dynamical_synapses_v1.py; u = U, x = 1 at the start)::

    u = U + (u - U) exp(-(t - t_last)/tau_f);  x = 1 + (x - 1) exp(-(t - t_last)/tau_d)
    ie_post += w u x   (ii_post from inhibitory neurons);  x *= 1 - u;  u += U (1 - u);  t_last = t

Randomness: the per-trial constants come from :func:`lsmarm.liquid.trial_constants` like every
backend. The noise current (and the exact semantics' reset voltage drawn at every spike) is either
Brian2's own generator, seeded from the trial seeds, or a supplied (steps, N) array (a ``TimedArray``,
row k used during step k, the last row repeating past the end; see
:class:`~lsmarm.backends.protocol.TrialSetup` ``noise`` and ``reset_draws``). Supplied arrays are padded
to a fixed number of rows (a power of two >= 1024) so that the compiled code does not change with the
trial length.

Compiled code: Brian2 caches the compiled extensions on disk (``~/.cython/brian_extensions``); this
module also reuses its networks within a process (:meth:`Brian2Backend.closed_loop` keeps one network
per ensemble layout). :attr:`Brian2Backend.timings` and :func:`compile_report` report what the first
run of each network cost (code generation plus compilation on a cold cache), it is not hidden.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..encoding import PopulationCode
from ..liquid import LiquidSpec, trial_constants
from ..readout import FILTER_TAU_MS, MembraneFilter
from .hostloop import HostLoop
from .protocol import Backend, ClosedLoopResult, ClosedLoopTask, TrialResult, TrialSetup, check_ensemble, check_setup

TARGETS = ("auto", "cython", "numpy")
SUPPORTED_SEMANTICS = ("bee", "exact")
_MIN_ROWS = 1024

_TARGET_CACHE: dict = {}
_NETWORK_CACHE: dict = {}
COMPILE_LOG: list = []
"""One record per network built in this process: {key, target, semantics, n, build_s, first_run_s}."""


def _b2():
    """Import brian2 lazily (it takes ~1 s) and quiet its logger's console output."""
    import brian2

    brian2.BrianLogger.log_level_warn()
    return brian2


def resolve_target(target: str = "auto") -> str:
    """The Brian2 code-generation target: ``"cython"`` when asked or when ``"auto"`` finds a working
    compiler, else ``"numpy"``; raises ``ValueError`` for an unknown target or cython without a
    compiler."""
    if target not in TARGETS:
        raise ValueError(f"target={target!r} is not allowed; choose one of {TARGETS}")
    if target == "numpy":
        return "numpy"
    if "cython" not in _TARGET_CACHE:
        _b2()
        from brian2.codegen.runtime.cython_rt import CythonCodeObject

        _TARGET_CACHE["cython"] = bool(CythonCodeObject.is_available())
    if _TARGET_CACHE["cython"]:
        return "cython"
    if target == "cython":
        raise ValueError("target='cython' is not available: Brian2's test compilation failed")
    return "numpy"


def _codeobj_class(target: str):
    if target == "cython":
        from brian2.codegen.runtime.cython_rt import CythonCodeObject

        return CythonCodeObject
    from brian2.codegen.runtime.numpy_rt import NumpyCodeObject

    return NumpyCodeObject


def _rows_bucket(steps: int) -> int:
    """Rows of a padded TimedArray: the smallest power of two >= max(steps, 1024)."""
    r = _MIN_ROWS
    while r < steps:
        r *= 2
    return r


def _padded(arr: np.ndarray, rows: int) -> np.ndarray:
    """(steps, n) -> (rows, n), the last row repeated (the protocol's 'past its end' rule)."""
    out = np.empty((rows, arr.shape[1]))
    out[: arr.shape[0]] = arr
    out[arr.shape[0]:] = arr[-1]
    return out


def _check_compatible(specs: Sequence[LiquidSpec]) -> LiquidSpec:
    """All liquids of one network share parameters, semantics, STP and delay rule; returns specs[0]."""
    if len(specs) < 1:
        raise ValueError("specs must hold at least one LiquidSpec")
    s0 = specs[0]
    for k, s in enumerate(specs):
        if s.semantics not in SUPPORTED_SEMANTICS:
            raise ValueError(f"specs[{k}].semantics={s.semantics!r} is not supported by the brian2 backend; "
                             f"choose one of {SUPPORTED_SEMANTICS}")
        for attr in ("params", "semantics", "stp", "delay_rule", "v_reset_per_spike", "refractory"):
            if getattr(s, attr) != getattr(s0, attr):
                raise ValueError(f"specs[{k}].{attr}={getattr(s, attr)!r} differs from specs[0]; one Brian2 "
                                 "network needs the same parameters and semantics for every liquid")
    return s0


# --------------------------------------------------------------------------------------------------
# the network


@dataclass
class _Layout:
    """Where each liquid sits in the stacked groups."""

    n: list
    offset: np.ndarray          # (L + 1,) neuron offsets
    n_inputs: int               # per liquid
    projections: list = field(default_factory=list)


class _BrianNetwork:
    """One Brian2 network of L stacked liquids (one NeuronGroup) with their input groups.

    Built once per (specs, code, target); every trial restores the stored initial state and writes the
    trial's constants, noise source and damage into the Brian2 variables."""

    def __init__(self, specs: Sequence[LiquidSpec], code: PopulationCode | None, target: str):
        b2 = _b2()
        t0 = time.perf_counter()
        self.specs = list(specs)
        self.spec0 = s0 = _check_compatible(self.specs)
        self.code = code
        self.target = target
        self.semantics = s0.semantics
        p = s0.params
        self.dt_ms = float(p.dt)
        L = len(self.specs)
        ns = [s.n for s in self.specs]
        offset = np.concatenate([[0], np.cumsum(ns)]).astype(np.int64)
        n_tot = int(offset[-1])
        n_in = code.n_inputs if code is not None else 0
        self.layout = _Layout(ns, offset, n_in, [code.projection(s.inhibitory) if code is not None else None
                                                 for s in self.specs])
        self.n_total = n_tot
        cls = _codeobj_class(target)
        ms, mV, nA, nF = b2.ms, b2.mV, b2.nA, b2.nF
        dt = p.dt * ms
        self.dt = dt
        self.per_spike = bool(s0.v_reset_per_spike) and s0.semantics == "exact"
        self.b14 = s0.semantics == "exact" and s0.refractory == "brian1.4"
        namespace = {
            "tau_m": p.tau_m * ms, "c_m": p.cm * nF, "tau_syn_E": p.tau_syn_E * ms,
            "tau_syn_I": p.tau_syn_I * ms, "v_rest": p.v_rest * mV, "v_thresh": p.v_thresh * mV,
            "v_reset_lo": p.v_reset[0] * mV, "v_reset_hi": p.v_reset[1] * mV,
        }
        self._rows = 0
        self._noise_ta = None
        self._reset_ta = None
        common = """
            ie : amp
            ii : amp
            i_offset : amp
            i_noise : amp
            sigma_noise : amp
            timer : second
            v_next : volt
            tau_refrac : second
            alive : boolean
        """
        if self.semantics == "bee":
            eqs = ("dv/dt = int(timer <= 0*second) * int(alive) * ((ie + ii + i_offset + i_noise)/c_m"
                   " + (v_rest - v)/tau_m) : volt\n" + common)
            G = b2.NeuronGroup(n_tot, eqs, method="euler", threshold="v >= v_thresh and alive",
                               reset="v = v_next\ntimer = tau_refrac", namespace=namespace, dt=dt,
                               codeobj_class=cls, name="liquid")
            G.thresholder["spike"].when, G.thresholder["spike"].order = "start", 0
            G.resetter["spike"].when, G.resetter["spike"].order = "start", 1
            decay = G.run_regularly("ie += -ie/tau_syn_E*dt\nii += -ii/tau_syn_I*dt", when="start", order=2,
                                    name="liquid_decay")
            G.state_updater.when, G.state_updater.order = "after_synapses", 1
            noise_when, noise_order = "after_synapses", 0
            clamp = G.run_regularly("v = clip(v, -v_thresh, v_thresh)\ntimer = clip(timer, 0*second, inf*second) - dt",
                                    when="after_synapses", order=2, name="liquid_clamp_timer")
            extra = [decay, clamp]
            rec_delay = dt
        elif self.b14:
            # Brian 1.4 as it ran (lsmarm.params, refractory "brian1.4"): no hold; a spike needs v > v_thresh and
            # next_allowed <= t (t = timestep dt in seconds, Brian 1.4's float test); one reset value per step
            # and liquid (the step's draw for the liquid's first neuron: reset_ta(t, first_i))
            from ..params import brian14_times

            namespace["b14_gap"] = brian14_times(p)[1] * b2.second
            eqs = ("dv/dt = ((ie + ii + i_offset + i_noise)/c_m + (v_rest - v)/tau_m) : volt (unless refractory)\n"
                   "die/dt = -ie/tau_syn_E : amp\ndii/dt = -ii/tau_syn_I : amp\n"
                   "next_allowed : second\nfirst_i : integer (constant)\n"
                   + common.replace("ie : amp\n", "").replace("ii : amp\n", ""))
            G = b2.NeuronGroup(n_tot, eqs, method="exact", threshold="v > v_thresh and next_allowed <= t",
                               refractory="not alive", reset="v = v_next\nnext_allowed = t + b14_gap",
                               namespace=namespace, dt=dt, codeobj_class=cls, name="liquid")
            noise_when, noise_order = "start", 0
            extra = []
            rec_delay = None
        else:
            eqs = ("dv/dt = ((ie + ii + i_offset + i_noise)/c_m + (v_rest - v)/tau_m) : volt (unless refractory)\n"
                   "die/dt = -ie/tau_syn_E : amp\ndii/dt = -ii/tau_syn_I : amp\n"
                   + common.replace("ie : amp\n", "").replace("ii : amp\n", ""))
            G = b2.NeuronGroup(n_tot, eqs, method="exact", threshold="v > v_thresh",
                               refractory="timer > 0*second or not alive",
                               reset="v = v_next\ntimer = dt", namespace=namespace, dt=dt,
                               codeobj_class=cls, name="liquid")
            tick = G.run_regularly("timer = clip(timer - dt, 0*second, inf*second)", when="after_groups",
                                   order=0, name="liquid_timer")
            noise_when, noise_order = "start", 0
            extra = [tick]
            rec_delay = None
        self.G = G
        # noise: own generator or a supplied TimedArray (toggled per trial; only the active one compiles)
        self.noise_own = G.run_regularly("i_noise = sigma_noise*randn()", when=noise_when, order=noise_order,
                                         name="liquid_noise_own")
        self.noise_supplied = G.run_regularly("i_noise = noise_ta(t, i)", when=noise_when, order=noise_order,
                                              name="liquid_noise_supplied")
        self.noise_supplied.active = False
        self.reset_own = self.reset_supplied = None
        if self.per_spike and self.b14:  # always a TimedArray: supplied rows or the kernel's own draws
            self.reset_supplied = G.run_regularly("v_next = reset_ta(t, first_i)", when="start", order=1,
                                                  name="liquid_reset_supplied")
        elif self.per_spike:
            self.reset_own = G.run_regularly("v_next = v_reset_lo + (v_reset_hi - v_reset_lo)*rand()",
                                             when="start", order=1, name="liquid_reset_own")
            self.reset_supplied = G.run_regularly("v_next = reset_ta(t, i)", when="start", order=1,
                                                  name="liquid_reset_supplied")
            self.reset_supplied.active = False
        self._set_timed_arrays(_MIN_ROWS)
        # recurrent synapses: E-pre into ie, I-pre into ii, created stably sorted by (pre, spec order)
        pre_all, post_all, w_all, d_all, tm = [], [], [], [], {"U": [], "D": [], "F": []}
        for li, s in enumerate(self.specs):
            order = np.argsort(s.pre, kind="stable")
            pre_all.append(s.pre[order] + offset[li])
            post_all.append(s.post[order] + offset[li])
            w_all.append(s.weight[order])
            d_all.append(s.delay_steps()[order])
            for k in tm:
                tm[k].append(getattr(s, k)[order])
        pre_all = np.concatenate(pre_all)
        post_all = np.concatenate(post_all)
        self.w_all = np.concatenate(w_all)
        d_all = np.concatenate(d_all)
        inh_all = np.concatenate([s.inhibitory for s in self.specs])
        self.inh_all = inh_all
        self.syn_liquid = np.concatenate([np.full(s.n_synapses, li) for li, s in enumerate(self.specs)])
        # spec synapse index of every created synapse (for damage masks given in spec order)
        self.syn_spec_index = np.concatenate([np.argsort(s.pre, kind="stable") for s in self.specs])
        self.syn = {}
        stp = bool(s0.stp) and self.semantics == "exact"
        for kind, target_var in (("E", "ie"), ("I", "ii")):
            sel = np.nonzero(inh_all[pre_all] == (kind == "I"))[0]
            if stp:
                model = "w : amp\nU : 1\ntau_d : second\ntau_f : second\nu : 1\nx : 1\nt_last : second"
                on_pre = ("u = U + (u - U)*exp(-(t - t_last)/tau_f)\n"
                          "x = 1 + (x - 1)*exp(-(t - t_last)/tau_d)\n"
                          f"{target_var}_post += w*u*x\n"
                          "x *= 1 - u\n"
                          "u += U*(1 - u)\n"
                          "t_last = t")
            else:
                model = "w : amp"
                on_pre = f"{target_var}_post += w"
            if not sel.size:  # Brian2 cannot push spikes through an empty Synapses object
                self.syn[kind] = (None, sel)
                continue
            S = b2.Synapses(G, G, model, on_pre=on_pre, dt=dt, codeobj_class=cls, name=f"recurrent_{kind}",
                            **({"delay": rec_delay} if rec_delay is not None else {}))
            S.connect(i=pre_all[sel], j=post_all[sel])
            if rec_delay is None:
                S.delay = d_all[sel] * dt
            if stp:
                S.U = np.concatenate(tm["U"])[sel]
                S.tau_d = np.concatenate(tm["D"])[sel] * ms
                S.tau_f = np.concatenate(tm["F"])[sel] * ms
            S.pre.order = 0
            self.syn[kind] = (S, sel)
        objs = [G, *extra] + [S for S, _ in self.syn.values() if S is not None]
        # inputs: a group of virtual input neurons per liquid firing where the flag is set
        self.inp = None
        if n_in:
            self.inp = b2.NeuronGroup(L * n_in, "fire : boolean", threshold="fire", reset="", dt=dt, codeobj_class=cls,
                                      name="inputs")
            ipre, ipost, iw = [], [], []
            for li, proj in enumerate(self.layout.projections):
                counts = np.diff(proj.start)
                ipre.append(np.repeat(np.arange(n_in), counts) + li * n_in)
                ipost.append(proj.post + offset[li])
                iw.append(proj.weight)
            Sin = b2.Synapses(self.inp, G, "w : amp", on_pre="ie_post += w", dt=dt, codeobj_class=cls,
                              name="input_synapses")
            Sin.connect(i=np.concatenate(ipre), j=np.concatenate(ipost))
            Sin.w = np.concatenate(iw) * nA
            Sin.pre.order = 1
            objs += [self.inp, Sin]
        self._driver = None
        op = b2.NetworkOperation(self._end_of_step, dt=dt, when="end", order=0, name="end_of_step")
        objs.append(op)
        self.net = b2.Network(*objs)
        self.net.store("built")
        self.build_s = time.perf_counter() - t0
        self.first_run_s = None

    # ----- timed arrays with a fixed name and padded shape (no recompilation per trial length)
    def _set_timed_arrays(self, rows: int, noise: np.ndarray | None = None, resets: np.ndarray | None = None):
        b2 = _b2()
        if rows != self._rows:
            z = np.zeros((rows, self.n_total))
            self._noise_ta = b2.TimedArray(z * b2.nA, dt=self.dt, name="noise_ta")
            self._reset_ta = b2.TimedArray(z * b2.mV, dt=self.dt, name="reset_ta")
            self.G.namespace["noise_ta"] = self._noise_ta
            self.G.namespace["reset_ta"] = self._reset_ta
            self._rows = rows
        # values in SI, in place (the compiled code reads the array it was given)
        if noise is not None:
            self._noise_ta.values[:] = _padded(noise, rows) * 1e-9
        if resets is not None:
            self._reset_ta.values[:] = _padded(resets, rows) * 1e-3

    def _arr(self, name: str, group=None):
        """The live numpy array behind a Brian2 variable (runtime device), for fast reads/writes."""
        g = self.G if group is None else group
        return g.variables[name].get_value()

    # ----- trial set-up
    def reset(self, setups: Sequence[TrialSetup]) -> None:
        """Restore the built state, then write every liquid's constants, noise source and damage."""
        if len(setups) != len(self.specs):
            raise ValueError(f"setups must have one TrialSetup per liquid ({len(self.specs)}), got {len(setups)}")
        self.net.restore("built")
        off = self.layout.offset
        v = np.empty(self.n_total)
        i_off = np.empty(self.n_total)
        v_res = np.empty(self.n_total)
        sigma = np.empty(self.n_total)
        alive = np.ones(self.n_total, dtype=bool)
        syn_alive = np.ones(self.w_all.size, dtype=bool)
        supplied = [s.noise is not None for s in setups]
        if any(supplied) and not all(supplied):
            raise ValueError("noise must be supplied for every liquid or for none")
        rsupplied = [getattr(s, "reset_draws", None) is not None for s in setups]
        if any(rsupplied) and not all(rsupplied):
            raise ValueError("reset_draws must be supplied for every liquid or for none")
        if any(rsupplied) and not self.per_spike:
            raise ValueError("reset_draws are only used by the 'exact' semantics with v_reset_per_spike")
        noise_rows = []
        reset_rows = []
        syn_start = np.concatenate([[0], np.cumsum([s.n_synapses for s in self.specs])])
        checked = [check_setup(st, spec, f"setups[{li}]") for li, (spec, st) in enumerate(zip(self.specs, setups))]
        for li, (spec, st) in enumerate(zip(self.specs, checked)):
            c = st.constants if st.constants is not None else trial_constants(spec, np.random.default_rng(st.seed))
            sl = slice(off[li], off[li + 1])
            v[sl], i_off[sl], v_res[sl] = c.v_init, c.i_offset, c.v_reset
            sigma[sl] = st.sigma
            if st.damage is not None:
                d = st.damage
                if d.neuron_alive is not None:
                    alive[sl] = np.asarray(d.neuron_alive, dtype=bool)
                if d.synapse_alive is not None:
                    m = np.asarray(d.synapse_alive, dtype=bool)
                    order = np.argsort(spec.pre, kind="stable")
                    syn_alive[syn_start[li]:syn_start[li + 1]] = m[order]
            if st.noise is not None:
                noise_rows.append(st.noise)
            if rsupplied[li]:
                reset_rows.append(st.reset_draws)
        self._arr("v")[:] = v * 1e-3
        self._arr("i_offset")[:] = i_off * 1e-9
        self._arr("v_next")[:] = v_res * 1e-3
        self._arr("sigma_noise")[:] = sigma * 1e-9
        self._arr("alive")[:] = alive
        self._arr("tau_refrac")[:] = np.concatenate([s.tau_refrac for s in self.specs]) * 1e-3
        # damage: dead synapses carry no weight
        for kind in ("E", "I"):
            S, sel = self.syn[kind]
            if S is not None:
                S.variables["w"].get_value()[:] = self.w_all[sel] * syn_alive[sel] * 1e-9
                if "u" in S.variables:
                    S.variables["u"].get_value()[:] = S.variables["U"].get_value()
                    S.variables["x"].get_value()[:] = 1.0
                    S.variables["t_last"].get_value()[:] = -1e9
        # noise / reset draws
        self.noise_supplied.active = bool(noise_rows)
        self.noise_own.active = not noise_rows
        self._b14_own = None
        if self.per_spike and self.b14:
            self._arr("first_i")[:] = np.repeat(off[:-1], np.diff(off))
            self._arr("next_allowed")[:] = -1.0
            if not reset_rows:  # the kernel's own per-step draws (lsmarm.backends.native.draw_resets)
                self._b14_own = [(int(st.seed), spec.n, spec.params.v_reset) for spec, st in zip(self.specs, checked)]
                reset_rows = self._b14_draws(_MIN_ROWS)
        elif self.b14:
            self._arr("next_allowed")[:] = -1.0
        elif self.per_spike:
            self.reset_supplied.active = bool(reset_rows)
            self.reset_own.active = not reset_rows
        rows_needed = max([a.shape[0] for a in noise_rows + reset_rows] + [1])
        rows = _rows_bucket(rows_needed)
        noise = None
        if noise_rows:
            T = max(a.shape[0] for a in noise_rows)
            noise = np.concatenate([_padded(a, T) for a in noise_rows], axis=1)
        resets = None
        if reset_rows:
            T = max(a.shape[0] for a in reset_rows)
            resets = np.concatenate([_padded(a, T) for a in reset_rows], axis=1)
        self._set_timed_arrays(rows, noise, resets)
        self.alive = alive
        # Brian2's generator (noise, reset draws): seeded from every liquid's seed
        seeds = [int(s.seed) & 0xFFFFFFFF for s in checked]
        self._seed = int(np.random.SeedSequence(seeds).generate_state(1)[0])
        self._seeded = False
        self.step_count = 0
        self.filters = [MembraneFilter(n, dt=self.dt_ms, tau=FILTER_TAU_MS) for n in self.layout.n]

    def _b14_draws(self, rows: int) -> list:
        """Per liquid (rows, n) reset rows of the "brian1.4" rule's own draws (the kernel's)."""
        from .native import draw_resets

        return [draw_resets(seed, rows, n, vr) for seed, n, vr in self._b14_own]

    def _extend_b14(self, steps: int) -> None:
        """Enough rows of the own reset draws for ``steps`` more steps (a larger TimedArray recompiles)."""
        need = self.step_count + steps
        if self._b14_own is not None and need > self._rows:
            rows = _rows_bucket(need)
            noise = self._noise_ta.values[: self._rows] * 1e9 if self.noise_supplied.active else None
            self._set_timed_arrays(rows, noise, np.concatenate(self._b14_draws(rows), axis=1))

    # ----- running
    def set_inputs(self, active: np.ndarray) -> None:
        """Set the input flags of the next step from (L, G) active global input indices (-1 = silent)."""
        if self.inp is None:
            if np.any(np.asarray(active) >= 0):
                raise ValueError("this network has no input code; active inputs must all be -1")
            return
        fire = self._arr("fire", self.inp)
        fire[:] = False
        a = np.asarray(active, dtype=np.int64).reshape(len(self.specs), -1)
        n_in = self.layout.n_inputs
        if np.any(a >= n_in):
            raise ValueError(f"active input indices must be in [-1, {n_in - 1}], got max {a.max()}")
        li, g = np.nonzero(a >= 0)
        fire[a[li, g] + li * n_in] = True

    def _end_of_step(self):
        k = self.step_count
        ss = self._arr("_spikespace")
        spk = np.zeros(self.n_total, dtype=bool)
        spk[ss[: ss[-1]]] = True
        self.step_count += 1
        if self._driver is not None:
            self._driver(k, spk)

    def run_steps(self, steps: int, driver) -> None:
        """Run ``steps`` steps in one ``net.run``; ``driver(k, spikes)`` is called at the end of every
        step k with the (n_total,) bool spikes of that step (it sets the next inputs)."""
        b2 = _b2()
        from brian2.devices.device import get_device

        dev = get_device()
        outside = np.random.get_state()  # Brian2's generator lives in numpy's global RandomState
        if not self._seeded:
            b2.seed(self._seed)
            self._seeded = True
        else:
            dev.set_random_state(self._rstate)
        self._extend_b14(steps)
        self._driver = driver
        t0 = time.perf_counter()
        try:
            self.net.run(steps * self.dt, namespace={})
        finally:
            self._driver = None
            self._rstate = dev.get_random_state()
            np.random.set_state(outside)
        el = time.perf_counter() - t0
        if self.first_run_s is None:
            self.first_run_s = el
            COMPILE_LOG.append({"target": self.target, "semantics": self.semantics, "n": self.n_total,
                                "liquids": len(self.specs), "build_s": self.build_s, "first_run_s": el,
                                "first_run_steps": int(steps)})
        self.last_run_s = el


_MAX_NETWORKS = 6


def _fingerprint(spec: LiquidSpec) -> str:
    """What a Brian2 network depends on: structure, STP, delays in steps, parameters, semantics."""
    import hashlib

    h = hashlib.sha256()
    for a in (spec.inhibitory, spec.pre, spec.post, spec.weight, spec.delay_steps(), spec.U, spec.D, spec.F):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr((spec.params, spec.semantics, spec.stp, spec.delay_rule, spec.v_reset_per_spike,
                   spec.refractory)).encode())
    return h.hexdigest()


def _code_fingerprint(code: PopulationCode | None) -> str:
    import hashlib

    if code is None:
        return "none"
    h = hashlib.sha256()
    for g in code.grids:
        h.update(np.asarray(g, dtype=np.float64).tobytes())
    h.update(repr((code.slice_size, code.amplitude, code.sigma, code.center_scale, code.excitatory_only)).encode())
    return h.hexdigest()


def _network(specs: Sequence[LiquidSpec], code: PopulationCode | None, target: str, reuse: bool) -> _BrianNetwork:
    """The network of these liquids and code: reused from the last few built (by content), else built."""
    if not reuse:
        return _BrianNetwork(specs, code, target)
    key = (tuple(_fingerprint(s) for s in specs), _code_fingerprint(code), target)
    if key in _NETWORK_CACHE:
        net = _NETWORK_CACHE.pop(key)
        _NETWORK_CACHE[key] = net  # most recently used last
        return net
    net = _BrianNetwork(specs, code, target)
    _NETWORK_CACHE[key] = net
    while len(_NETWORK_CACHE) > _MAX_NETWORKS:
        _NETWORK_CACHE.pop(next(iter(_NETWORK_CACHE)))
    return net


def clear_networks() -> None:
    """Forget the networks kept for reuse in this process (the on-disk compiled code stays)."""
    _NETWORK_CACHE.clear()


def compile_report() -> list:
    """Records of the networks built in this process: target, semantics, size, build and first-run
    seconds (the first run includes code generation and, on a cold cache, compilation)."""
    return [dict(r) for r in COMPILE_LOG]


# --------------------------------------------------------------------------------------------------
# the backend


OPTIONS = ("target", "reuse", "threads")


def _check_options(options: dict) -> None:
    unknown = set(options) - set(OPTIONS)
    if unknown:
        raise ValueError(f"unknown option(s) {sorted(unknown)}; allowed: {OPTIONS}")
    th = options.get("threads", 1)
    if th is not None and int(th) < 1:
        raise ValueError(f"threads={th} is out of range; allowed [1, inf)")


class Brian2Backend(Backend):
    """Brian2 reference simulator of one :class:`LiquidSpec` (see the module docstring).

    options: ``target`` ("auto" | "cython" | "numpy"), ``reuse`` (keep the network for later
    instances of the same spec and code in this process; default True), ``threads`` (accepted for
    the protocol's sake; Brian2's runtime mode runs in one thread)."""

    name = "brian2"

    def __init__(self, spec: LiquidSpec, code: PopulationCode | None = None, **options):
        super().__init__(spec, code, **options)
        _check_options(options)
        self.target = resolve_target(options.get("target", "auto"))
        self._net = _network([spec], code, self.target, bool(options.get("reuse", True)))

    @property
    def timings(self) -> dict:
        """Seconds: network build, first run (code generation + compile on a cold cache), last run."""
        n = self._net
        return {"target": self.target, "build_s": n.build_s, "first_run_s": n.first_run_s,
                "last_run_s": getattr(n, "last_run_s", None)}

    def reset(self, setup: TrialSetup) -> None:
        """Start a trial (constants, state, noise source, damage) from ``setup``."""
        self._net.reset([setup])
        self._net.owner = self
        self._ready = True

    def _check_ready(self):
        super()._check_ready()
        if getattr(self._net, "owner", None) is not self:
            raise ValueError("another trial (e.g. closed_loop) has reset this shared Brian2 network since this "
                             "backend's reset; call reset(setup) again")

    def _check_active(self, active, n_rows=None) -> np.ndarray:
        a = np.asarray(active, dtype=np.int64)
        G = self.code.n_groups if self.code is not None else a.shape[-1] if a.ndim else 0
        if n_rows is None:
            a = a.reshape(-1)
            if self.code is not None and a.shape != (G,):
                raise ValueError(f"active must be shaped ({G},), got {a.shape}")
        else:
            if a.ndim != 2 or (self.code is not None and a.shape[1] != G):
                raise ValueError(f"active must be shaped (T, {G}), got {a.shape}")
        if np.any(a < -1):
            raise ValueError("active input indices must be >= -1")
        return a

    def step(self, active: np.ndarray) -> np.ndarray:
        """One step (one ``net.run(dt)``, ~50 ms of Brian2 overhead) with (G,) active inputs."""
        self._check_ready()
        a = self._check_active(active)
        net = self._net
        net.set_inputs(a[None, :])
        out = {}

        def driver(k, spk):
            out["s"] = spk

        net.run_steps(1, driver)
        net.filters[0].update(out["s"])
        return out["s"]

    def read_filter(self) -> np.ndarray:
        """(N,) membrane-filter read after the last step (zeros before the first)."""
        self._check_ready()
        return self._net.filters[0].read()

    def run(self, active: np.ndarray, record_v: bool = False, filtered: bool = True) -> TrialResult:
        """A whole open-loop trial of (T, G) active inputs in one ``net.run``."""
        self._check_ready()
        a = self._check_active(active, n_rows=True)
        T = a.shape[0]
        net = self._net
        N = self.spec.n
        spikes = np.zeros((T, N), dtype=bool)
        filt = np.zeros((T, N)) if filtered else None
        vrec = np.zeros((T, N)) if record_v else None
        k0 = net.step_count
        vv = net._arr("v") if record_v else None
        filt_obj = net.filters[0]

        def driver(k, spk):
            r = k - k0
            spikes[r] = spk
            read = filt_obj.update(spk)  # the filter follows every step, read or not
            if filtered:
                filt[r] = read
            if record_v:
                vrec[r] = vv * 1e3
            if r + 1 < T:
                net.set_inputs(a[r + 1][None, :])

        if T:
            net.set_inputs(a[0][None, :])
            net.run_steps(T, driver)
        return TrialResult(spikes=spikes, filtered=filt, v=vrec)

    @classmethod
    def closed_loop(cls, specs: Sequence[LiquidSpec], task: ClosedLoopTask, setups: Sequence[TrialSetup],
                    record_outputs: bool = False, record_spikes: bool = False, **options) -> ClosedLoopResult:
        """One closed-loop trial of an ensemble in one Brian2 network and one ``net.run``; the readout,
        the combination of outputs and the encoding of the next input run in a network operation at
        the end of every step (see :mod:`lsmarm.backends.protocol`). Any plant and input map: the
        host loop steps the plant in the same network operation."""
        _check_options(options)
        specs = check_ensemble(specs, task)
        L = len(specs)
        target = resolve_target(options.get("target", "auto"))
        net = _network(specs, task.code, target, bool(options.get("reuse", True)))
        net.reset(list(setups))
        net.owner = None
        loop = HostLoop(specs, task)
        steps = int(task.steps)
        off = net.layout.offset
        outputs = np.zeros((steps, loop.n_out_rows, loop.J)) if record_outputs else None
        rasters = [np.zeros((steps, s.n), dtype=bool) for s in specs] if record_spikes else None

        def driver(k, spk):
            states = []
            for li in range(L):
                s_l = spk[off[li]:off[li + 1]]
                if rasters is not None:
                    rasters[li][k] = s_l
                states.append(net.filters[li].update(s_l))
            outs = loop.step(k, states)
            if outputs is not None:
                outputs[k] = outs
            if k + 1 < steps:
                net.set_inputs(loop.active(k + 1))

        net.set_inputs(loop.active(0))
        net.run_steps(steps, driver)
        return ClosedLoopResult(command=loop.command, outputs=outputs, spikes=rasters, state=loop.states)


# --------------------------------------------------------------------------------------------------
# benchmark rows: the first-compile cost (make bench)

_FIRST_RUN_SCRIPT = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from brian2 import prefs
cache = sys.argv[1]
if cache:
    prefs.codegen.runtime.cython.cache_dir = cache
from lsmarm.backends.brian2 import Brian2Backend
from lsmarm.backends.protocol import ClosedLoopTask, TrialSetup
from lsmarm.encoding import baxter_code
from lsmarm.liquid import bee_liquid
spec = bee_liquid([1604, 4865, 5606, 394, 3298])
rng = np.random.default_rng(0)
task = ClosedLoopTask(code=baxter_code(), readouts=[(rng.normal(0, 0.02, (4, 600)), rng.normal(0, 0.1, 4))],
                      bias=np.zeros(4), range_=np.ones(4), start=np.array([0.1, -0.2, 0.3, 0.0]), steps=1000,
                      mode="single")
t1 = time.perf_counter()
Brian2Backend.closed_loop([spec], task, [TrialSetup(seed=1)], target=sys.argv[2])
t2 = time.perf_counter()
Brian2Backend.closed_loop([spec], task, [TrialSetup(seed=2)], target=sys.argv[2])
t3 = time.perf_counter()
print(json.dumps({"setup_s": t1 - t0, "first_trial_s": t2 - t1, "second_trial_s": t3 - t2}))
"""


def first_compile_cost(cold: bool = True, target: str = "auto") -> dict:
    """Seconds of the first 1000-step closed-loop ``bee`` trial in a fresh process (code generation,
    and with ``cold`` a Cython compilation into an empty cache folder), of the second trial in that
    process, and of the imports + liquid build before them."""
    import json
    import subprocess
    import sys
    import tempfile

    target = resolve_target(target)
    with tempfile.TemporaryDirectory(prefix="brian2-cold-cache-") as tmp:
        cache = tmp if cold else ""
        out = subprocess.run([sys.executable, "-c", _FIRST_RUN_SCRIPT, cache, target], capture_output=True,
                             text=True, check=True)
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    rec.update({"cold_cache": bool(cold), "target": target})
    return rec


def brian2_bench_rows(target: str = "auto") -> list:
    """Benchmark records (``lsmarm.bench`` format) of the Brian2 first-compile cost: the first
    1000-step closed-loop trial of a fresh process with a cold and with a warm compiled-code cache."""
    rows = []
    for cold in (True, False):
        r = first_compile_cost(cold, target)
        ms = r["first_trial_s"] * 1e3
        rows.append({"case": "closed_single_1000", "backend": f"brian2-first-run-{'cold' if cold else 'warm'}-cache",
                     "ms_per_trial": ms, "min": ms, "max": ms, "runs": 1, "floor_ratio": None,
                     "note": (f"{r['target']}: first trial of a fresh process "
                              f"({'code generation + compilation into an empty cache' if cold else 'code generation, compiled code from the cache'}); "
                              f"second trial {r['second_trial_s'] * 1e3:.0f} ms; imports + liquid {r['setup_s']:.1f} s")})
    return rows
