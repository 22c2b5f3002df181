"""A bit-level emulator of sPyNNaker 7.4.1's IF_curr_exp tick, and the ``"spinnaker"`` backend.

The emulator runs a :class:`~spinnaker.description.Description` (its raw s16.15 parameters, derived
constants and 32-bit synaptic words), not the float LiquidSpec. One tick ``t`` of a liquid
population, in the order of sPyNNaker 7.4.1's c_main.c, neuron_impl_standard.h, neuron_model_lif_impl.h
and synapses.c (all values raw integers)::

    slot = t & (slots - 1)
    for type in (exc, inh), every neuron:                          # process_ring_buffers
        if rb[type][slot] > 0: isyn[type] += decay_s1615(rb << shift[type], init[type])   (wrapping add)
        rb[type][slot] = 0
    every live neuron:                                             # neuron_do_timestep_update
        if timer <= 0:
            I = exc - inh + i_offset + current      (wrapping adds; current = the NoisyCurrentSource)
            alpha = mul_k(I, R) + v_rest            (mul_k: 64-bit product >> 15, floor, wrap)
            V = alpha - mul_k(exp_TC, alpha - V)
        else: timer -= 1
        if V >= v_thresh (raw bits): V = v_reset; timer = T_refract; spike
        isyn[type] = decay_s1615(isyn[type], decay[type])         (floor)
    delivery: the spikes of tick t in ascending neuron order, then the input source spikes of tick t
    in ascending order; each source's row of words, in order: slot (t + delay) & (slots - 1) of the
    target's uint16 ring buffer of the word's type += weight, saturating at 0xFFFF (counted).

Counters, like sPyNNaker's provenance, per core of the population: ``saturations`` (ring-buffer
additions that saturated), ``wraps`` (adds or multiplies of the neuron update whose int32 result
wrapped; the chip does not count these, it just wraps), ``spikes``.

The noise is the NoisyCurrentSource arithmetic ``current = mean + mul_k(stdev, z)``. Option ``noise``:

- ``"pcg"`` (the default, as before): ``z`` the s16.15 rounding of a standard normal draw from numpy
  PCG64 seeded by (trial seed, "SPIN");
- ``"chip"``: the chip's own generator, :mod:`spinnaker.chip_noise` (spinn_common 7.4.1's mars_kiss64
  and inverse-CDF Gaussian, 16 bits in, s16.15 out), one 4-word state per noise source, one draw per
  neuron of a core per tick in neuron order. Option ``noise_sources``: ``"core"`` (one source per
  core's slice, each with its own seed ``chip_noise.source_seed(trial seed, core)``: what the
  exported script injects with ``PopulationView.inject``) or ``"population"`` (one source for the
  population: sPyNNaker writes the same seed, ``source_seed(trial seed, 0)``, to every core, so the
  cores' streams start alike and neurons i and i + 256 of two full cores get the same noise every
  tick). :func:`noise_seeds` gives the seeds, which the exported script records.

A supplied noise array (nA) is converted to s16.15 per tick and used as ``current`` directly
(:func:`trial_noise` gives either generator's currents as such an array, so that the float model can
run a trial on the very same noise).

Membrane recording (option ``v_recording``): ``"after"`` (the default) records V after each tick's
update; ``"before"`` is the board's convention (sPyNNaker records V at the start of
``neuron_do_timestep_update``, neuron_impl_standard.h, before the state update): tick t's record is
the V that tick t - 1 left (the initial v at tick 0).

Two cores implement the tick: :class:`NumpyCore` (slow, readable, the reference) and
:class:`NativeCore` (the C++ integer core ``lsmarm._kernel.SpinCore``, native/spinnaker_core.cpp);
they agree bit for bit (tests/test_spinnaker_emulator.py). A core, and a :class:`SpinnakerBackend`, serve
one thread at a time: the trial belongs to the thread that reset it, and a second thread's call raises
RuntimeError; the closed loop's cached cores are per thread.

The host side of the closed loop (encoder, membrane filter, readout, de-normalisation, ensemble
combination) runs once per tick in float64, exactly as :mod:`lsmarm.backends.protocol` describes. The
Baxter joint loop on the C++ core runs whole in one kernel call (``_kernel.spin_closed_loop``: the
native backend's host arithmetic over the SpinCores, with the host link below); any other plant or
input map, or the numpy core, runs tick by tick through :class:`~lsmarm.backends.hostloop.HostLoop`.
Both give the same bits (tests/test_spinnaker_emulator.py).
An input chosen after tick k-1's readout is sent by the input source at tick k and, with the
minimum delay of one tick, acts at tick k+1. Two closed-loop options model a host on a real machine:

- ``host_latency`` d (ticks, 0 = lock step as above, up to 64): the input the host computes from the
  spikes of tick k - 1 is sent by the input source at tick k + d (the first d ticks send the
  start posture's input, which the host sends before the run);
- ``packet_loss`` p in [0, 1): every spike packet is lost with probability p, independently: an
  input spike the host sends (the source does not fire it) and a liquid spike sent to the host (the
  host's filter misses it; the liquid's own recurrent delivery is on chip and unaffected). The losses
  are drawn from PCG64 seeded by (the liquids' trial seeds, "LOSS").

Bee-to-SpiNNaker differences (Euler vs closed-form exponentials, the one-step threshold delay, the
clamp, ...) are listed in :data:`spinnaker.description.BEE_DIFFERENCES`; the emulator always runs the
chip's semantics, whatever ``spec.semantics`` says.
"""

from __future__ import annotations

import functools
import threading
from typing import Sequence

import numpy as np

from lsmarm.encoding import PopulationCode
from lsmarm.liquid import LiquidSpec, trial_constants
from lsmarm.backends.protocol import (Backend, ClosedLoopResult, ClosedLoopTask, NonFiniteError, TrialResult,
                                      TrialSetup, check_ensemble, check_setup)
from lsmarm.backends.hostloop import HostLoop
from lsmarm.readout import FILTER_TAU_MS, MembraneFilter

from . import chip_noise
from . import description as D
from .export import describe

CORES = ("native", "numpy")
MAX_SLOTS = 1 << 16
"""Ring-buffer delay slots a core accepts (a word's delay field has fewer than 16 bits)."""
OPTIONS = ("core", "neurons_per_core", "max_expected_summed_weight", "input_delay_ticks", "threads", "noise",
           "noise_sources", "v_recording", "host_latency", "packet_loss")
NOISE_KINDS = ("pcg", "chip")
NOISE_SOURCES = ("core", "population")
V_RECORDING = ("after", "before")
MAX_LATENCY = 64
_NOISE_DOMAIN = 0x5350494E  # "SPIN"
_LOSS_DOMAIN = 0x4C4F5353  # "LOSS"

_I32 = 2 ** 31
_M32 = 2 ** 32


# --------------------------------------------------------------------------------------------------
# integer helpers (numpy int64 holding int32 values)


def _wrap(x: np.ndarray, counter: np.ndarray | None = None, mask: np.ndarray | None = None) -> np.ndarray:
    """Wrap int64 values to int32; add 1 to ``counter[i]`` for every element that wrapped."""
    w = ((x + _I32) % _M32) - _I32
    if counter is not None:
        bad = w != x
        if mask is not None:
            bad &= mask
        counter += bad
    return w


def _mul(a: np.ndarray, b: np.ndarray, counter=None, mask=None) -> np.ndarray:
    """mul_k elementwise: (a * b) >> 15, wrapped to int32 (counted)."""
    return _wrap((a * b) >> 15, counter, mask)


def noise_currents(rng: np.random.Generator, steps: int, n: int, mean_raw: int, stdev_raw: int) -> np.ndarray:
    """(steps, n) int32 NoisyCurrentSource currents ``mean + mul_k(stdev, z)``, z = s16.15 of N(0, 1) drawn by
    ``rng.standard_normal((steps, n))``; with a PCG64 generator the kernel draws them (``_kernel.spin_noise``,
    numpy's ziggurat on numpy's tables, :func:`zig_tables`) and advances ``rng`` as numpy would: the same bits
    as :func:`noise_currents_numpy`."""
    bg = rng.bit_generator
    st = bg.state
    if st.get("bit_generator") != "PCG64" or stdev_raw != int(stdev_raw) or not -_I32 <= int(stdev_raw) < _I32 \
            or not -_I32 <= int(mean_raw) < _I32:
        return noise_currents_numpy(rng, steps, n, mean_raw, stdev_raw)
    from lsmarm import _kernel

    m64 = (1 << 64) - 1
    s, inc = int(st["state"]["state"]), int(st["state"]["inc"])
    ki, wi, fi = zig_tables()
    cur, hi, lo = _kernel.spin_noise(s >> 64, s & m64, inc >> 64, inc & m64, ki, wi, fi, int(steps), int(n),
                                     int(mean_raw), int(stdev_raw))
    st["state"]["state"] = (int(hi) << 64) | int(lo)
    bg.state = st
    return cur


@functools.lru_cache(maxsize=1)
def zig_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """numpy's standard-normal ziggurat tables (ki, wi, fi), read from numpy itself: a PCG64 set to emit a chosen
    word r (= idx + 2^9 rabs: layer idx, 52-bit rabs) draws ``rabs * wi[idx]`` when ``rabs < ki[idx]`` with that one
    word, so wi is the draw at rabs = 1 (accepted in the wedge test for the layer whose ki is 0) and ki the first
    rabs that needs a second word (a binary search); fi[i] = exp(-x_i^2 / 2) at the layer edges x_i = 2^52 wi[i]
    (fi[0] = 1), as numpy's table generator computes them."""
    mult = 2549297995355413924 << 64 | 4865540595714422341
    mask = (1 << 128) - 1
    inv = pow(mult, -1, 1 << 128)
    bg = np.random.PCG64(0)
    g = np.random.Generator(bg)

    def draw(idx: int, rabs: int, hi: int = 0) -> tuple[float, int]:
        s1 = (hi << 64) | ((idx | (rabs << 9)) ^ hi)  # hi < 2^58: no rotation, the output is hi ^ lo
        bg.state = {"bit_generator": "PCG64", "state": {"state": ((s1 - 1) * inv) & mask, "inc": 1},
                    "has_uint32": 0, "uinteger": 0}
        x = float(g.standard_normal())
        s, k, now = s1, 1, int(bg.state["state"]["state"])
        while s != now and k < 64:
            s, k = (s * mult + 1) & mask, k + 1
        return x, k

    ki = np.zeros(256, np.uint64)
    wi = np.zeros(256)
    for idx in range(256):
        x, k = draw(idx, 1)
        h = 0
        while k != 1:  # not on the first word: find a second word that accepts x = wi[idx]
            h += 1
            x, k = draw(idx, 1, h)
            if k == 2:
                break
            if h > 10000:
                raise RuntimeError(f"numpy's ziggurat layer {idx} could not be read")
        wi[idx] = x
        lo, hi = -1, 1 << 52  # draw(lo) on one word, draw(hi) not
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if draw(idx, mid)[1] == 1 else (lo, mid)
        ki[idx] = hi
    fi = np.exp(-0.5 * (wi * 2.0 ** 52) ** 2)
    fi[0] = 1.0
    return ki, wi, fi


def noise_currents_numpy(rng: np.random.Generator, steps: int, n: int, mean_raw: int, stdev_raw: int) -> np.ndarray:
    """:func:`noise_currents` in numpy (any generator; the reference of the kernel's draws)."""
    s = rng.standard_normal((steps, n))
    s *= D.S1615_SCALE
    np.rint(s, out=s)
    if s.size and (s.min() < -_I32 or s.max() > _I32 - 1):
        s.clip(-_I32, _I32 - 1, out=s)
    z = s.astype(np.int64)
    z *= int(stdev_raw)
    z >>= 15
    mean = int(mean_raw)
    # the wraps change nothing when every value and its sum with the mean are int32 (the usual case)
    if not z.size or (z.min() >= -_I32 and z.max() < _I32 and z.min() + mean >= -_I32 and z.max() + mean < _I32):
        if mean:
            z += mean
    else:
        z = _wrap(_wrap(z) + mean)
    return z.astype(np.int32)


def noise_generator(seed: int) -> np.random.Generator:
    """The emulator's noise generator of a trial: PCG64 seeded by (seed, "SPIN")."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed) & 0xFFFFFFFFFFFFFFFF, _NOISE_DOMAIN])))


def noise_seeds(seed: int, n_cores: int, sources: str = "core") -> list[tuple[int, int, int, int]]:
    """The 4-word mars_kiss64 state each core's noise source starts from in a trial of ``seed``:
    ``"core"``: one source per core's slice, seeds ``source_seed(seed, c)``; ``"population"``: one source,
    its seed ``source_seed(seed, 0)`` on every core (what sPyNNaker does with one source)."""
    if sources not in NOISE_SOURCES:
        raise ValueError(f"noise_sources={sources!r} is not allowed; choose one of {NOISE_SOURCES}")
    return [chip_noise.source_seed(seed, c if sources == "core" else 0) for c in range(int(n_cores))]


def trial_noise(seed: int, steps: int, n: int, sigma: float, noise: str = "pcg", sources: str = "core",
                neurons_per_core: int = 256) -> np.ndarray:
    """(steps, n) float64 nA: the NoisyCurrentSource currents the emulator draws for a trial of ``seed``
    with stdev ``sigma`` nA (the s16.15 values decoded, so ``TrialSetup(noise=...)`` with this array gives
    the emulator the very same bits, and the float model the same noise)."""
    if noise not in NOISE_KINDS:
        raise ValueError(f"noise={noise!r} is not allowed; choose one of {NOISE_KINDS}")
    stdev = int(D.to_s1615(sigma, "noise_sigma"))
    if noise == "pcg":
        if sources != "core":
            raise ValueError("noise_sources='population' needs noise='chip' (the PCG64 noise has no sources)")
        return D.from_s1615(noise_currents(noise_generator(seed), int(steps), int(n), 0, stdev))
    sizes = [len(range(lo, min(int(n), lo + int(neurons_per_core)))) for lo in range(0, int(n), int(neurons_per_core))]
    return D.from_s1615(chip_noise.population_currents(noise_seeds(seed, len(sizes), sources), int(steps), sizes, 0,
                                                       stdev))


# --------------------------------------------------------------------------------------------------
# the network of one liquid population, as the cores need it


class _Net:
    """Everything one liquid population's cores need from a description (raw integers)."""

    def __init__(self, desc: D.Description, pop: str):
        p = desc.population(pop)
        if p["kind"] != "IF_curr_exp":
            raise ValueError(f"population {pop!r} is a {p['kind']}, not an IF_curr_exp liquid")
        self.pop = pop
        self.n = int(p["n"])
        self.npc = desc.neurons_per_core
        self.cores = p["cores"]
        sp = p["synapses"]
        self.shifts = [int(s) for s in sp["shifts"]]
        self.slots = int(sp["delay_slots"])
        self.ibits = int(sp["idx_bits"])
        self.dbits = int(sp["delay_bits"])
        # the sizes the cores allocate (a description built in memory is not validated by load())
        if not (1 <= self.slots <= MAX_SLOTS and self.slots & (self.slots - 1) == 0):
            raise ValueError(f"population {pop!r}: delay_slots={self.slots} is out of range; allowed a power of two "
                             f"in [1, {MAX_SLOTS}]")
        if not (self.ibits >= 1 and self.dbits >= 0 and self.ibits + 1 + self.dbits <= 16):
            raise ValueError(f"population {pop!r}: idx_bits={self.ibits}, delay_bits={self.dbits} are out of range; "
                             "allowed idx_bits >= 1 and idx_bits + 1 + delay_bits <= 16")
        if not 1 <= self.n <= D.MAX_NEURONS:
            raise ValueError(f"population {pop!r}: n={self.n} is out of range; allowed [1, {D.MAX_NEURONS}]")
        prm = desc.neuron_params(pop)
        der = desc.derived(pop)
        self.v_rest = prm["v_rest"].astype(np.int64)
        self.v_thresh = prm["v_thresh"].astype(np.int64)
        self.i_offset = prm["i_offset"].astype(np.int64)
        self.v_reset = prm["v_reset"].astype(np.int64)
        self.v_init = prm["v_init"].astype(np.int64)
        self.r = der["r_membrane"].astype(np.int64)
        self.exp_tc = der["exp_tc"].astype(np.int64)
        self.t_refract = der["t_refract"].astype(np.int64)
        self.decay = [der["decay_E"].astype(np.int64), der["decay_I"].astype(np.int64)]
        self.init = [der["init_E"].astype(np.int64), der["init_I"].astype(np.int64)]
        # incoming projections: from this population (recurrent) and from SpikeSourceArrays (input)
        self.sources = []  # (kind 0 recurrent / 1 input, n_pre, words, rows, blocks)
        self.n_inputs = 0
        for pr in desc.incoming(pop):
            pre = desc.population(pr["pre"])
            if pr["pre"] == pop:
                kind = 0
            elif pre["kind"] == "SpikeSourceArray":
                kind = 1
                if self.n_inputs and self.n_inputs != pre["n"]:
                    raise ValueError(f"population {pop!r} has two input sources of different sizes")
                self.n_inputs = int(pre["n"])
            else:
                raise ValueError(f"projection {pr['name']!r} connects two liquids; the emulator runs each liquid "
                                 "population on its own")
            nm = pr["name"]
            self.sources.append((kind, int(pre["n"]), desc.arrays[f"{nm}.words"], desc.arrays[f"{nm}.rows"],
                                 desc.arrays[f"{nm}.blocks"]))
        self.core_of = np.arange(self.n) // self.npc
        self.n_cores = len(self.cores)


# --------------------------------------------------------------------------------------------------
# the readable numpy core


class NumpyCore:
    """The tick in plain numpy integer arithmetic (slow, readable; the reference for :class:`NativeCore`)."""

    def __init__(self, desc: D.Description, pop: str):
        self.net = net = _Net(desc, pop)
        # rows of words per source neuron, per source kind, in block order (target cores ascending)
        self.rows = {0: [[] for _ in range(net.n)], 1: [[] for _ in range(net.n_inputs)]}
        for kind, n_pre, words, rows, blocks in net.sources:
            for b in blocks:
                sc, tc, slo, shi, tlo, ro = (int(x) for x in b)
                for i in range(shi - slo):
                    a, e = int(rows[ro + i]), int(rows[ro + i + 1])
                    if e > a:
                        self.rows[kind][slo + i].append((words[a:e], tlo))
        self.reset(net.v_init, net.i_offset, net.v_reset, None)

    def reset(self, v_init, i_offset, v_reset, alive) -> None:
        """Start a trial: raw (N,) v_init, i_offset, v_reset; (N,) bool alive (None = all)."""
        n = self.net.n
        self.v = np.asarray(v_init, dtype=np.int64).copy()
        self.i_off = np.asarray(i_offset, dtype=np.int64).copy()
        self.v_res = np.asarray(v_reset, dtype=np.int64).copy()
        self.alive = np.ones(n, bool) if alive is None else np.asarray(alive, bool).copy()
        self.isyn = np.zeros((2, n), dtype=np.int64)
        self.timer = np.zeros(n, dtype=np.int64)
        self.rb = np.zeros((2, self.net.slots, n), dtype=np.int64)
        self.t = 0
        self.sat = np.zeros(n, dtype=np.int64)
        self.wraps = np.zeros(n, dtype=np.int64)
        self.nspk = np.zeros(n, dtype=np.int64)

    def _deliver(self, word_rows, t: int) -> None:
        net = self.net
        mask = net.slots - 1
        for words, tlo in word_rows:
            wf, dl, typ, idx = D.decode_words(words, net.ibits, net.dbits)
            tgt = tlo + idx
            slot = (t + dl) & mask
            if np.unique(tgt).size == tgt.size:
                acc = self.rb[typ, slot, tgt] + wf
                over = acc > 0xFFFF
                self.sat[tgt[over]] += 1
                self.rb[typ, slot, tgt] = np.minimum(acc, 0xFFFF)
            else:  # repeated targets in one row: add one word at a time
                for j in range(tgt.size):
                    acc = self.rb[typ[j], slot[j], tgt[j]] + wf[j]
                    if acc > 0xFFFF:
                        self.sat[tgt[j]] += 1
                        acc = 0xFFFF
                    self.rb[typ[j], slot[j], tgt[j]] = acc

    def tick(self, inputs: np.ndarray, current: np.ndarray) -> np.ndarray:
        """One tick with the input source neurons that fire now (indices, -1 ignored) and the (N,) raw
        current-source currents; returns (N,) bool spikes."""
        net = self.net
        t = self.t
        slot = t & (net.slots - 1)
        live = self.alive
        # 1. ring buffers -> synaptic currents
        for typ in (D.EXC, D.INH):
            rb = self.rb[typ, slot]
            add = ((rb << net.shifts[typ]) * net.init[typ]) >> 32
            self.isyn[typ] = _wrap(self.isyn[typ] + np.where(rb > 0, add, 0), self.wraps, live)
            self.rb[typ, slot] = 0
        # 2. neuron update
        cur = np.asarray(current, dtype=np.int64)
        upd = live & (self.timer <= 0)
        I = _wrap(self.isyn[D.EXC] - self.isyn[D.INH], self.wraps, upd)
        I = _wrap(I + self.i_off, self.wraps, upd)
        I = _wrap(I + cur, self.wraps, upd)
        alpha = _wrap(_mul(I, net.r, self.wraps, upd) + net.v_rest, self.wraps, upd)
        diff = _wrap(alpha - self.v, self.wraps, upd)
        v_new = _wrap(alpha - _mul(net.exp_tc, diff, self.wraps, upd), self.wraps, upd)
        self.v = np.where(upd, v_new, self.v)
        self.timer = np.where(live & ~upd, self.timer - 1, self.timer)
        spikes = live & (self.v >= net.v_thresh)
        self.v = np.where(spikes, self.v_res, self.v)
        self.timer = np.where(spikes, net.t_refract, self.timer)
        for typ in (D.EXC, D.INH):
            self.isyn[typ] = np.where(live, (self.isyn[typ] * net.decay[typ]) >> 32, self.isyn[typ])
        self.nspk += spikes
        # 3. delivery: this tick's spikes, then this tick's input source spikes
        for i in np.nonzero(spikes)[0]:
            self._deliver(self.rows[0][i], t)
        ins = np.unique(np.asarray(inputs, dtype=np.int64))
        for u in ins[ins >= 0]:
            if u >= net.n_inputs:
                raise ValueError(f"input index {u} is out of range; allowed [-1, {net.n_inputs - 1}]")
            self._deliver(self.rows[1][u], t)
        self.t += 1
        return spikes

    def run(self, inputs: np.ndarray, currents: np.ndarray, record_v: bool = False):
        """T ticks: (T, G) input indices, (T, N) raw currents; returns (spikes (T, N) bool, v (T, N) int32 | None)."""
        T = inputs.shape[0]
        spk = np.zeros((T, self.net.n), dtype=bool)
        vv = np.zeros((T, self.net.n), dtype=np.int32) if record_v else None
        for k in range(T):
            spk[k] = self.tick(inputs[k], currents[k])
            if record_v:
                vv[k] = self.v
        return spk, vv

    def counters(self) -> dict:
        """Per core: saturations, wraps, spikes (int64 arrays)."""
        c = self.net.core_of
        k = self.net.n_cores
        return {"saturations": np.bincount(c, self.sat, k).astype(np.int64),
                "wraps": np.bincount(c, self.wraps, k).astype(np.int64),
                "spikes": np.bincount(c, self.nspk, k).astype(np.int64)}

    def state(self) -> dict:
        """Raw state: v, isyn_exc, isyn_inh, timer (int32), ring buffers (2, slots, N) uint16, tick."""
        return {"v": self.v.astype(np.int32), "isyn_exc": self.isyn[0].astype(np.int32),
                "isyn_inh": self.isyn[1].astype(np.int32), "timer": self.timer.astype(np.int32),
                "ring": self.rb.astype(np.uint16), "t": self.t}


# --------------------------------------------------------------------------------------------------
# the C++ core


class NativeCore:
    """The same tick in C++ (``lsmarm._kernel.SpinCore``); same interface as :class:`NumpyCore`."""

    def __init__(self, desc: D.Description, pop: str):
        from lsmarm import _kernel

        if not hasattr(_kernel, "SpinCore"):
            raise ValueError("lsmarm._kernel has no SpinCore: rebuild the native module (pip install -e .)")
        self.net = net = _Net(desc, pop)
        i32 = lambda a: np.ascontiguousarray(a, dtype=np.int32)  # noqa: E731
        u32 = lambda a: np.ascontiguousarray(a, dtype=np.uint32)  # noqa: E731
        srcs = [(int(kind), int(n_pre), u32(w), np.ascontiguousarray(r, np.int64), np.ascontiguousarray(b, np.int64))
                for kind, n_pre, w, r, b in net.sources]
        self._c = _kernel.SpinCore(net.n, net.npc, net.n_inputs, i32(net.r), i32(net.exp_tc), i32(net.v_rest),
                                   i32(net.v_thresh), i32(net.t_refract), u32(net.decay[0]), u32(net.decay[1]),
                                   u32(net.init[0]), u32(net.init[1]), net.shifts[0], net.shifts[1], net.slots,
                                   net.ibits, net.dbits, srcs)
        self.reset(net.v_init, net.i_offset, net.v_reset, None)

    def reset(self, v_init, i_offset, v_reset, alive) -> None:
        """Start a trial (see :meth:`NumpyCore.reset`)."""
        n = self.net.n
        a = np.ones(n, np.uint8) if alive is None else np.asarray(alive, bool).astype(np.uint8)
        self._c.reset(np.ascontiguousarray(v_init, np.int32), np.ascontiguousarray(i_offset, np.int32),
                      np.ascontiguousarray(v_reset, np.int32), a)

    def tick(self, inputs: np.ndarray, current: np.ndarray) -> np.ndarray:
        """One tick (see :meth:`NumpyCore.tick`)."""
        return self._c.tick(np.ascontiguousarray(inputs, np.int64).reshape(-1),
                            np.ascontiguousarray(current, np.int32)).astype(bool)

    def run(self, inputs: np.ndarray, currents: np.ndarray, record_v: bool = False):
        """T ticks in one call (see :meth:`NumpyCore.run`)."""
        spk, vv = self._c.run(np.ascontiguousarray(inputs, np.int64), np.ascontiguousarray(currents, np.int32),
                              bool(record_v))
        return spk.astype(bool), (vv if record_v else None)

    def counters(self) -> dict:
        """Per core: saturations, wraps, spikes."""
        return {k: np.asarray(v, dtype=np.int64) for k, v in self._c.counters().items()}

    def state(self) -> dict:
        """Raw state (see :meth:`NumpyCore.state`)."""
        s = dict(self._c.state())
        s["ring"] = np.asarray(s["ring"]).reshape(2, self.net.slots, self.net.n)
        return s


def make_core(desc: D.Description, pop: str, core: str = "native"):
    """A core running population ``pop`` of ``desc``: ``"native"`` (C++) or ``"numpy"`` (reference)."""
    if core not in CORES:
        raise ValueError(f"core={core!r} is not allowed; choose one of {CORES}")
    return NativeCore(desc, pop) if core == "native" else NumpyCore(desc, pop)


# --------------------------------------------------------------------------------------------------
# trial set-up shared by the backend's single-liquid and ensemble paths


class _Liquid:
    """One liquid in a trial: its description, core, trial currents and filter.

    One thread at a time (:meth:`use`): the trial belongs to the thread that reset it, and a call while
    another thread's call runs raises RuntimeError (the NumpyCore has no guard of its own; the C++ core
    has, native/guard.hpp)."""

    def __init__(self, spec: LiquidSpec, code: PopulationCode | None, options: dict):
        self._lock = threading.Lock()
        self._owner = None
        self.spec = spec
        self.code = code
        self.options = options
        self.desc = describe([spec], code, neurons_per_core=options.get("neurons_per_core", 256),
                             max_expected_summed_weight=options.get("max_expected_summed_weight"),
                             input_delay_ticks=options.get("input_delay_ticks", 1))
        self.core_name = options.get("core", "native")
        self.noise = options.get("noise", "pcg")
        self.noise_sources = options.get("noise_sources", "core")
        self.core = make_core(self.desc, "liquid0", self.core_name)
        self._intact = self.core
        self.dt = self.desc.dt
        self.G = code.n_groups if code is not None else 0

    def use(self, resetting: bool = False):
        """Context of one call: refuses a second thread (RuntimeError); ``resetting`` makes the calling
        thread the trial's owner."""
        liq = self

        class _Use:
            def __enter__(self_):
                if not liq._lock.acquire(blocking=False):
                    raise RuntimeError("this SpinnakerBackend is in use by a call in another thread; a simulator "
                                       "object serves one thread at a time: make one per thread (separate objects "
                                       "run in parallel)")
                me = threading.get_ident()
                if not resetting and liq._owner is not None and liq._owner != me:
                    liq._lock.release()
                    raise RuntimeError("this SpinnakerBackend's trial was started (reset) by another thread; a "
                                       "simulator object serves one thread at a time: make one per thread")
                if resetting:
                    liq._owner = me

            def __exit__(self_, *exc):
                liq._lock.release()

        return _Use()

    def reset(self, setup: TrialSetup, steps_hint: int = 0) -> None:
        with self.use(resetting=True):
            self._reset(setup)

    def _reset(self, setup: TrialSetup) -> None:
        spec = self.spec
        st = check_setup(setup, spec, "setup", reset_draws_used=False)
        c = st.constants if st.constants is not None else trial_constants(spec, np.random.default_rng(st.seed))
        alive = None
        self.core = self._intact
        if st.damage is not None:
            dmg = st.damage
            if dmg.neuron_alive is not None:
                alive = np.asarray(dmg.neuron_alive, bool)
            if dmg.synapse_alive is not None:
                sp = self.desc.synapse_params("liquid0")
                d = describe([spec], self.code, neurons_per_core=self.desc.neurons_per_core,
                             max_expected_summed_weight=sp["max_expected_summed_weight"],
                             input_delay_ticks=self.options.get("input_delay_ticks", 1),
                             synapse_alive=[np.asarray(dmg.synapse_alive, bool)])
                self.core = make_core(d, "liquid0", self.core_name)
        self.alive = np.ones(spec.n, bool) if alive is None else alive
        self.core.reset(D.to_s1615(c.v_init, "v_init"), D.to_s1615(c.i_offset, "i_offset"),
                        D.to_s1615(c.v_reset, "v_reset"), alive)
        self.stdev = int(D.to_s1615(st.sigma, "noise_sigma"))
        self.supplied = None if st.noise is None else D.to_s1615(st.noise, "noise")
        self.rng = noise_generator(st.seed)
        self.seed = st.seed
        self.kiss = (noise_seeds(st.seed, self.core.net.n_cores, self.noise_sources)
                     if self.noise == "chip" else None)
        self.kiss_start = None if self.kiss is None else list(self.kiss)
        self.k = 0
        self.filter = MembraneFilter(spec.n, dt=self.dt, tau=FILTER_TAU_MS)

    def currents(self, steps: int) -> np.ndarray:
        """(steps, N) raw currents of the next ``steps`` ticks."""
        k0 = self.k
        if self.supplied is not None:
            if k0 + steps <= self.supplied.shape[0]:
                out = self.supplied[k0:k0 + steps]  # (a view: the closed loop reads a whole trial's rows at once)
            else:
                rows = np.minimum(np.arange(k0, k0 + steps), self.supplied.shape[0] - 1)
                out = self.supplied[rows]
        elif self.kiss is not None:
            net = self.core.net
            sizes = [hi - lo for lo, hi in net.cores]
            out = chip_noise.population_currents(self.kiss, steps, sizes, 0, self.stdev)
            self.kiss = [chip_noise.kiss_jump(s, steps * m) for s, m in zip(self.kiss, sizes)]
        else:
            out = noise_currents(self.rng, steps, self.spec.n, 0, self.stdev)
        self.k += steps
        return out

    def check_active(self, a: np.ndarray, rows: bool) -> np.ndarray:
        a = np.asarray(a, dtype=np.int64)
        if rows:
            if a.ndim != 2 or a.shape[1] != self.G:
                raise ValueError(f"active must be shaped (T, {self.G}), got {a.shape}")
        else:
            a = a.reshape(-1)
            if a.shape != (self.G,):
                raise ValueError(f"active must be shaped ({self.G},), got {a.shape}")
        n_in = self.code.n_inputs if self.code is not None else 0
        if a.size and (a.min() < -1 or a.max() >= n_in):
            raise ValueError(f"active input indices must be in [-1, {n_in - 1}]")
        return a


def _check_options(options: dict) -> dict:
    unknown = set(options) - set(OPTIONS)
    if unknown:
        raise ValueError(f"unknown option(s) {sorted(unknown)}; allowed: {', '.join(OPTIONS)}")
    for name, allowed in (("noise", NOISE_KINDS), ("noise_sources", NOISE_SOURCES), ("v_recording", V_RECORDING)):
        if name in options and options[name] not in allowed:
            raise ValueError(f"{name}={options[name]!r} is not allowed; choose one of {allowed}")
    if options.get("noise_sources", "core") != "core" and options.get("noise", "pcg") != "chip":
        raise ValueError("noise_sources='population' needs noise='chip' (the PCG64 noise has no sources)")
    d = options.get("host_latency", 0)
    if isinstance(d, (bool, np.bool_)) or not isinstance(d, (int, np.integer)) or not 0 <= d <= MAX_LATENCY:
        raise ValueError(f"host_latency={d!r} is out of range; allowed integers in [0, {MAX_LATENCY}] ticks")
    p = options.get("packet_loss", 0.0)
    if isinstance(p, (bool, np.bool_)) or not isinstance(p, (int, float, np.integer, np.floating)) or not 0 <= p < 1:
        raise ValueError(f"packet_loss={p!r} is out of range; allowed [0, 1)")
    return options


class SpinnakerBackend(Backend):
    """Backend ``"spinnaker"``: the LiquidSpec exported to a description and run by the integer emulator.

    options: ``core`` ("native" C++ | "numpy" reference), ``neurons_per_core`` (256),
    ``max_expected_summed_weight`` ((exc, inh) nA, default the worst case), ``input_delay_ticks`` (1),
    ``threads`` (accepted for the protocol; the emulator runs on one thread), ``noise`` ("pcg" | "chip"),
    ``noise_sources`` ("core" | "population"), ``v_recording`` ("after" | "before", the board's) and, for
    closed loops, ``host_latency`` (ticks) and ``packet_loss`` (probability): see the module docstring.
    The emulator always runs the chip's semantics; ``spec.semantics`` is recorded, not used.
    After a trial, :meth:`counters` gives the provenance-like counters per core and
    :meth:`noise_seeds` the chip-noise sources' seeds."""

    name = "spinnaker"

    def __init__(self, spec: LiquidSpec, code: PopulationCode | None = None, **options):
        super().__init__(spec, code, **_check_options(options))
        self._liq = _Liquid(spec, code, options)
        self.description = self._liq.desc

    def reset(self, setup: TrialSetup) -> None:
        """Start a trial: constants (s16.15), noise source, damage."""
        self._liq.reset(setup)
        self._ready = True

    def step(self, active: np.ndarray) -> np.ndarray:
        """One tick with (G,) active input indices (sent now, acting next tick); (N,) bool spikes."""
        self._check_ready()
        L = self._liq
        with L.use():
            a = L.check_active(active, rows=False)
            cur = L.currents(1)[0]
            s = L.core.tick(a, cur)
            L.filter.update(s)
        return s

    def run(self, active: np.ndarray, record_v: bool = False, filtered: bool = True) -> TrialResult:
        """A whole open-loop trial of (T, G) active inputs; v in mV (s16.15 decoded, after each tick)."""
        self._check_ready()
        L = self._liq
        with L.use():
            a = L.check_active(active, rows=True)
            T = a.shape[0]
            cur = L.currents(T)
            v0 = L.core.state()["v"] if record_v and self.options.get("v_recording", "after") == "before" else None
            spk, vv = L.core.run(a, cur, record_v)
            if v0 is not None and T:
                vv = np.concatenate([np.asarray(v0, np.int32)[None, :], np.asarray(vv)[:-1]])
            # the stepwise filter continues across run/step calls
            reads = [L.filter.update(spk[r]) for r in range(T)]
        filt = (np.stack(reads) if T else np.zeros((0, self.spec.n))) if filtered else None
        return TrialResult(spikes=spk, filtered=filt, v=None if vv is None else D.from_s1615(vv))

    def read_filter(self) -> np.ndarray:
        """(N,) membrane-filter read after the last tick (zeros before the first)."""
        self._check_ready()
        return self._liq.filter.read()

    def counters(self) -> dict:
        """Per core of the liquid: saturations, wraps, spikes (int64 arrays)."""
        return self._liq.core.counters()

    def noise_seeds(self) -> list | None:
        """The 4-word seeds the trial's chip-noise sources started from, per core (None: not chip noise)."""
        self._check_ready()
        return None if self._liq.kiss_start is None else [tuple(s) for s in self._liq.kiss_start]

    @classmethod
    def closed_loop(cls, specs: Sequence[LiquidSpec], task: ClosedLoopTask, setups: Sequence[TrialSetup],
                    record_outputs: bool = False, record_spikes: bool = False, **options) -> ClosedLoopResult:
        """One closed-loop trial (protocol semantics, any plant) with every liquid on the emulator and the
        host loop in float64 (``host_latency`` and ``packet_loss`` model the host's link). ``extras``:
        ``counters`` (per liquid the per-core counters), ``noise_seeds`` (per liquid the chip-noise seeds
        per core, or None), ``lost`` (input and output spikes lost) and, with the option
        ``record_inputs=True``, ``inputs`` ((steps, L, G) input indices sent per tick, after losses)."""
        record_inputs = bool(options.pop("record_inputs", False))
        _check_options(options)
        latency = int(options.get("host_latency", 0))
        loss = float(options.get("packet_loss", 0.0))
        specs = check_ensemble(specs, task)
        L = len(specs)
        if len(setups) != L:
            raise ValueError(f"setups must have one TrialSetup per liquid ({L}), got {len(setups)}")
        liqs = _ensemble(specs, task.code, options)
        for lq, st in zip(liqs, setups):
            lq.reset(st)
        name = f"the trial (seed {', '.join(str(st.seed) for st in setups)})"
        steps = int(task.steps)
        cur = [lq.currents(steps) for lq in liqs]
        lossy = np.random.default_rng(np.random.SeedSequence([int(st.seed) & 0xFFFFFFFFFFFFFFFF for st in setups]
                                                             + [_LOSS_DOMAIN])) if loss > 0 else None
        args = (specs, task, liqs, cur, latency, loss, lossy, name, record_outputs, record_spikes, record_inputs)
        if task.joint_position and all(isinstance(lq.core, NativeCore) for lq in liqs):
            command, outputs, rasters, inputs, lost, states = _kernel_loop(*args)
        else:
            command, outputs, rasters, inputs, lost, states = _host_loop(*args)
        extras = {"counters": [lq.core.counters() for lq in liqs], "lost": lost,
                  "noise_seeds": [lq.kiss_start for lq in liqs]}
        if inputs is not None:
            extras["inputs"] = inputs
        return ClosedLoopResult(command=command, outputs=outputs, spikes=rasters, state=states, extras=extras)


def _loss_masks(lossy, loss: float, steps: int, L: int, G: int, sizes: list, chunk: int = 256):
    """The host loop's packet-loss draws, made in advance in its order: per tick L x G (the inputs), then each
    liquid's N (its spikes), as one stream from ``lossy``; (steps, L, G) and per liquid (steps, N) uint8 masks of
    the packets lost."""
    width = L * G + sum(sizes)
    cuts = np.cumsum([L * G] + list(sizes))
    ins = np.empty((steps, L, G), dtype=np.uint8)
    outs = [np.empty((steps, n), dtype=np.uint8) for n in sizes]
    for k0 in range(0, steps, chunk):
        k1 = min(steps, k0 + chunk)
        lost = lossy.random((k1 - k0) * width).reshape(k1 - k0, width) < loss
        ins[k0:k1] = lost[:, :L * G].reshape(k1 - k0, L, G)
        for li, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
            outs[li][k0:k1] = lost[:, a:b]
    return ins, outs


def _kernel_loop(specs, task, liqs, cur, latency, loss, lossy, name, record_outputs, record_spikes, record_inputs):
    """The closed loop in one kernel call (``_kernel.spin_closed_loop``): the SpinCores, the kernel's host
    arithmetic (the native backend's Baxter loop), the host link; the same bits as :func:`_host_loop`."""
    from lsmarm import _kernel
    from lsmarm.backends.native import MODE_CODE

    checked = task.check(specs)
    L = len(specs)
    grid = task.code.grid_table()
    coefs = [np.ascontiguousarray(c, dtype=np.float64) for c, _ in checked.readouts]
    icpts = np.array([np.asarray(i, dtype=np.float64) for _, i in checked.readouts])
    in_drop = out_drop = None
    if lossy is not None:
        in_drop, out_drop = _loss_masks(lossy, loss, int(checked.steps), L, task.code.n_groups,
                                        [s.n for s in specs])
    try:
        command, outputs, spikes, inputs, lost = _kernel.spin_closed_loop(
            [lq.core._c for lq in liqs], MODE_CODE[task.mode], grid, coefs, icpts, checked.bias, checked.span,
            checked.start, int(checked.steps), np.asarray(checked.alive, bool),
            [np.ascontiguousarray(c, np.int32) for c in cur], float(liqs[0].filter.e), latency, in_drop, out_drop,
            bool(record_outputs), bool(record_spikes), bool(record_inputs))
    except _kernel.NonFiniteError as e:
        raise NonFiniteError(name, e.step, e.quantity, e.index, e.value, e.liquid) from None
    states = None
    if task.plant is not None:  # a JointPositionPlant: its state is the command
        states = command.copy()
    return command, outputs, spikes, inputs, np.asarray(lost, dtype=np.int64), states


def _host_loop(specs, task, liqs, cur, latency, loss, lossy, name, record_outputs, record_spikes, record_inputs):
    """The closed loop tick by tick in Python (:class:`~lsmarm.backends.hostloop.HostLoop`): any plant, any
    input map, either core."""
    L = len(specs)
    loop = HostLoop(specs, task, name)
    steps = int(task.steps)
    outputs = np.zeros((steps, loop.n_out_rows, loop.J)) if record_outputs else None
    rasters = [np.zeros((steps, s.n), dtype=bool) for s in specs] if record_spikes else None
    inputs = np.zeros((steps, L, task.code.n_groups), dtype=np.int64) if record_inputs else None
    lost = np.zeros(2, dtype=np.int64)  # inputs, outputs
    pending = []  # inputs computed, not yet sent (host latency)
    first = None
    for k in range(steps):
        act = loop.active(k)
        if latency:
            if first is None:
                first = act
            pending.append(act)
            act = pending.pop(0) if len(pending) > latency else first
        if lossy is not None:
            drop = (lossy.random(act.shape) < loss) & (act >= 0)
            lost[0] += int(drop.sum())
            act = np.where(drop, -1, act)
        if inputs is not None:
            inputs[k] = act
        states = []
        for li, lq in enumerate(liqs):
            s = lq.core.tick(act[li], cur[li][k])
            if rasters is not None:
                rasters[li][k] = s
            if lossy is not None:
                heard = s & (lossy.random(s.shape[0]) >= loss)
                lost[1] += int(s.sum() - heard.sum())
                s = heard
            states.append(lq.filter.update(s))
        outs = loop.step(k, states)
        if outputs is not None:
            outputs[k] = outs
    return loop.command, outputs, rasters, inputs, lost, loop.states


_ENSEMBLE_CACHE: dict = {}


def _ensemble(specs, code, options) -> list:
    """One :class:`_Liquid` per spec; the same spec object shares its description and core (serial mode
    uses 5 copies of one liquid, which must still be 5 independent cores), within one thread (another
    thread's closed loops get cores of their own)."""
    key_opts = tuple(sorted((k, repr(v)) for k, v in options.items() if k != "threads"))
    out = []
    used = {}
    me = threading.get_ident()
    for s in specs:
        key = (me, id(s), id(code), key_opts, used.get(id(s), 0))
        used[id(s)] = used.get(id(s), 0) + 1
        hit = _ENSEMBLE_CACHE.get(key)
        if hit is None or hit[0] is not s or hit[1] is not code:
            hit = (s, code, _Liquid(s, code, options))
            _ENSEMBLE_CACHE[key] = hit
        out.append(hit[2])
    if len(_ENSEMBLE_CACHE) > 64:
        _ENSEMBLE_CACHE.clear()
    return out
