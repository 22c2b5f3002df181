"""A SpiNNaker-style fixed-point network description (format ``lsmarm.spinnaker-description``, v1).

Everything below follows sPyNNaker 7.4.1 (PyPI ``spynnaker==1!7.4.1``; SpiNNakerManchester/sPyNNaker,
C code under neural_modelling/), SpiNNFrontEndCommon 7.4.1 and spinn_common 7.4.1; each part names the
source files it follows. Units: ms, mV, nA, nF; raw fixed-point values are integers.

Fixed point (spinn_common include/stdfix-full-iso.h, sPyNNaker src/common/maths-util.h; host side
SpiNNFrontEndCommon spinn_front_end_common/interface/ds/data_type.py, ``DataType.S1615``)
    s16.15 (``REAL``/``accum``): raw int32, value = raw / 2^15, range [-65536, 65535.99997].
    u0.32 (``UFRACT``): raw uint32, value = raw / 2^32. The host converts a parameter with
    ``int(round(Decimal(str(v)) * 2^15))`` (round half to even) and refuses values out of range;
    :func:`to_s1615` does the same. Chip arithmetic (:func:`mul_k`, :func:`kdivk`, :func:`expk`, ...)
    is ported bit for bit: multiplies truncate toward -inf and wrap, adds wrap.

Derived constants (neuron_model_lif_impl.h, synapse_types/exp_synapse_utils.h; computed by the chip at
start-up; here by :func:`chip_constants`)
    ``ts = kdivui(time_step, 1)``, ``R = kdivk(tau_m, c_m)``, ``exp_TC = expk(-kdivk(ts, tau_m))``
    (s16.15), ``T_refract = lif_ceil_accum(kdivk(tau_refrac, ts))`` (ticks), per synapse type
    ``decay = expulr(-kdivk(ts, tau_syn))`` (u0.32), ``init = decay_s1615_to_u032(kdivk(tau_syn, ts),
    0xFFFFFFFF - decay)`` (u0.32).

Cores and synaptic words (synapse_row.h; spynnaker/pyNN/models/neuron/synapse_dynamics/
synapse_dynamics_static.py; 256 neurons per core from spynnaker/pyNN/utilities/constants.py)
    Each population is split into cores of at most ``neurons_per_core`` (default 256) neurons,
    ``core c`` holding the slice ``[c * npc, min(n, (c + 1) * npc))``. A projection is stored per
    (source core, target core) block as rows of 32-bit words, one row per source neuron:
    ``weight << 16 | delay << (idx_bits + 1) | type << idx_bits | target_index_in_core`` with
    ``idx_bits = ceil(log2(neurons_per_core))``, ``weight = rint(|w| * 2^(15 - shift)) & 0xFFFF``
    (numpy ``rint``: half to even; masked, not clipped -- a masked field is counted in the report),
    ``delay`` the delay in ticks masked to ``delay_bits = log2(delay_slots)`` bits (the ring-buffer
    slot is ``(t + delay) & (slots - 1)``, so a delay equal to ``slots`` is stored as 0 and still lands
    ``slots`` ticks later). Weights that quantise to 0 are left out of the rows (they add nothing on
    the chip) and counted in the report. Signs are dropped on the chip, so synapses of excitatory
    neurons form the ``excitatory`` projection (type 0) and those of inhibitory neurons the
    ``inhibitory`` one (type 1); a weight whose sign disagrees with its projection is refused.

Weight shift (spynnaker/pyNN/models/neuron/population_vertex.py)
    Per target population and synapse type: ``shift = max(0, ceil(log2(W)))`` plus 1 if
    ``2^shift <= W`` (sPyNNaker's rule) for ``W`` the maximum expected summed weight per tick. By
    default ``W`` is the worst case over the population's neurons: the sum of |w| of all incoming
    recurrent synapses of the type plus, for the excitatory type, the largest input weight of each
    input group (exactly one input neuron per group fires per tick). With that ``W`` the uint16 ring
    buffers cannot saturate. ``max_expected_summed_weight=(exc, inh)`` overrides it, as sPyNNaker's
    ``additional_parameters={"max_expected_summed_weight": [exc, inh]}`` does.

Delays (population_vertex.py; spynnaker/pyNN/models/neural_projections/connectors/
from_list_connector.py; synapse_io.py)
    ``delay_ticks = max(1, rint(d / dt))`` (FromListConnector rounds, then clips to the minimum
    delay of one tick); ``slots = 2^ceil(log2(max delay))`` must not exceed
    ``2^(14 - idx_bits - 1)`` (32 ticks at 256 neurons per core): longer delays need sPyNNaker's delay
    extensions, which this format does not describe, so they are refused.

Inputs, noise, readouts
    The input population code is a ``SpikeSourceArray`` population per liquid (its spikes are chosen
    by the host every tick, from the fed-back joints) with an excitatory projection of delay
    ``input_delay_ticks`` (default 1: a source spike sent at tick k acts at tick k + 1). The noise
    current is a ``NoisyCurrentSource(mean=0, stdev=sigma, dt=time step)`` per liquid (the chip draws
    ``mean + stdev * N(0, 1)`` per tick per neuron). The trained readouts (coefficients, intercepts),
    bias and range are stored in s16.15 *and* float64: the readout runs on the host from live spikes
    (SpiNNaker has no readout), so the float64 copy is what a host uses; the s16.15 copy and its error
    in the report show what an on-chip readout would lose.

Neuron parameter ranges (:data:`PARAM_RANGES`, checked by :func:`validate` on the raw values)
    s16.15 holds [-65536, 65536) in every unit, but the chip computes with the parameters: the closed
    form ``alpha - exp_TC (alpha - V)`` subtracts voltages, the threshold test compares them, and the
    start-up divisions ``kdivk(tau_m, cm)``, ``kdivk(ts, tau_m)``, ``kdivk(tau_refrac, ts)``,
    ``kdivk(ts, tau_syn)`` and ``kdivk(tau_syn, ts)`` wrap silently when a quotient reaches 65536. The
    ranges are the physically sensible part of what s16.15 represents well:

    - ``v_init``, ``v_rest``, ``v_reset``, ``v_thresh`` in [-1000, 1000] mV: membrane potentials lie within
      about -100..+60 mV (0..15 mV on Bee's shifted scale); the difference of two allowed voltages (at
      most 2000 mV) stays far inside s16.15, while its extremes are meaningless (a threshold of -65536 mV,
      raw INT32_MIN, fires every neuron in every tick);
    - ``i_offset`` in [-1000, 1000] nA (1 uA; Bee's liquids use about 14 nA);
    - ``cm`` in [0.001, 1000] nF (1 pF to 1 uF; below 1 pF the s16.15 value, raw 33, is off by more than
      1.5%); ``tau_m``, ``tau_syn_E``, ``tau_syn_I`` in [0.01, 10000] ms (raw >= 328: under 0.2% rounding;
      faster than any membrane or synapse, slower than any); ``tau_refrac`` in [0, 10000] ms;
    - ``time_step`` equal to the machine time step, ``time_step_us`` in [1, 10^6] us;
    - and each quotient above below 65536 (:func:`chip_constants` refuses a division that would wrap).

Files: ``manifest.json`` (format, version, sections below, and for every array its file, dtype,
shape and SHA-256) and one ``<array>.npy`` per array; ``report.json`` and ``report.md`` hold the
quantisation report. :func:`load` validates all of it and refuses a corrupted, truncated or hostile
description with a :class:`DescriptionError` naming the file, field or array: the manifest is checked
whole (every field's type and range) before any array is read; an array's file must be a plain
``.npy`` name inside the folder (no path, no ``..``, nothing resolving elsewhere) and is read without
pickles, its header's dtype and shape compared with the manifest's before any data is read. Limits
(the project's largest export, chapter 5's five 600-neuron liquids with inputs and readouts, has a
49.5 KB manifest and 160 arrays of 0.86 MB in all, the largest 57,504 bytes): :data:`MAX_NEURONS`
(2^20) neurons per population, 1024 populations, 4096 projections, 65536 arrays, 256 MiB per array
and 1 GiB in all, 16 MiB for manifest.json and report.json.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path

import numpy as np

from lsmarm.thesis_data import read_npy

FORMAT = "lsmarm.spinnaker-description"
VERSION = 1

S1615_SCALE = 1 << 15
S1615_MIN = -65536.0
S1615_MAX = (2 ** 31 - 1) / S1615_SCALE
U032_ONE = 0xFFFFFFFF  # exp_synapse_utils.h's 1.0ulr read as the largest u0.32 value (ISO TR 18037 rule)
MAX_RING_BUFFER_BITS = 14
TYPE_BITS = 1
EXC, INH = 0, 1
RECEPTORS = ("excitatory", "inhibitory")
MAX_SHIFT = 15

NEURON_PARAMS = ("v_init", "v_rest", "cm", "tau_m", "i_offset", "v_reset", "tau_refrac", "v_thresh",
                 "tau_syn_E", "tau_syn_I", "time_step")
"""Per-neuron s16.15 parameters the host sends (IF_curr_exp: LIF + exponential synapses + static threshold)."""
PARAM_RANGES = {
    "v_init": (-1000.0, 1000.0, "mV"), "v_rest": (-1000.0, 1000.0, "mV"), "v_reset": (-1000.0, 1000.0, "mV"),
    "v_thresh": (-1000.0, 1000.0, "mV"), "i_offset": (-1000.0, 1000.0, "nA"), "cm": (0.001, 1000.0, "nF"),
    "tau_m": (0.01, 10000.0, "ms"), "tau_refrac": (0.0, 10000.0, "ms"), "tau_syn_E": (0.01, 10000.0, "ms"),
    "tau_syn_I": (0.01, 10000.0, "ms"),
}
"""Allowed (low, high, unit) of each neuron parameter but ``time_step`` (the machine step); see the module
docstring for how they follow from s16.15 and the chip's arithmetic."""
TIME_STEP_US_RANGE = (1, 1_000_000)
"""Allowed machine time steps (us): 1 us (s16.15 raw 33, the smallest step within 1.5% of its value) to 1 s."""

MAX_NEURONS = 1 << 20
"""Neurons per population (4096 cores of 256); the project's liquids have 600."""
MAX_POPULATIONS = 1024
MAX_PROJECTIONS = 4096
MAX_ARRAYS = 65536
MAX_ARRAY_BYTES = 256 << 20
MAX_TOTAL_BYTES = 1 << 30
MAX_JSON_BYTES = 16 << 20
"""Size of manifest.json and of report.json."""
MAX_NAME_CHARS = 256
MAX_READOUT_OUTPUTS = 1024
MAX_INPUT_GROUPS = 1024

DERIVED = ("r_membrane", "exp_tc", "t_refract", "decay_E", "decay_I", "init_E", "init_I")
"""Constants the chip derives at start-up (:func:`chip_constants`)."""
_DERIVED_DTYPES = {"r_membrane": np.int32, "exp_tc": np.int32, "t_refract": np.int32, "decay_E": np.uint32,
                   "decay_I": np.uint32, "init_E": np.uint32, "init_I": np.uint32}

BEE_DIFFERENCES = (
    "membrane: Bee integrates by forward Euler, v += (I/C_m + (v_rest - v)/tau_m) dt; the chip uses the "
    "closed form V = alpha - exp_TC (alpha - V), alpha = I R + v_rest, with exp_TC in s16.15",
    "synapses: Bee decays currents by forward Euler (factor 1 - dt/tau) before delivery; the chip adds "
    "w * init (init = (tau/dt)(1 - e^(-dt/tau))) then decays by e^(-dt/tau) after the neuron update",
    "threshold: Bee detects v >= v_thresh one step after the crossing; the chip resets in the crossing tick",
    "clamp: Bee clamps v to [-v_thresh, v_thresh]; the chip has no clamp",
    "refractory: Bee holds v at v_reset for the refractory time in ms; the chip holds V for "
    "ceil(tau_refrac/dt) ticks and still integrates nothing while the timer counts down",
    "delays: Bee delivers a spike one step later with no delay; the chip's minimum delay is one tick, "
    "and an input spike sent at tick k acts at tick k + 1",
    "noise: Bee adds N(0, sigma) nA per step; the chip's NoisyCurrentSource adds mean + stdev * N(0, 1) "
    "computed in s16.15 with a truncating multiply",
    "arithmetic: Bee computes in float32 (we use float64); the chip in s16.15 with truncating multiplies, "
    "floors in every decay, wrapping adds and 16-bit weights with a per-type shift",
)


# --------------------------------------------------------------------------------------------------
# host conversion


def to_s1615(values, name: str = "value") -> np.ndarray:
    """Host float -> s16.15 raw int32 (``int(round(Decimal(str(v)) * 2^15))``: round half to even).

    Raises ``ValueError`` naming ``name`` for NaN or a value outside [-65536, 65535.99997]."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.size >= 4096:  # (a trial's noise: values already on the grid convert in one kernel pass)
        from lsmarm import _kernel

        raw = _kernel.spin_grid_s1615(np.ascontiguousarray(arr))
        if raw is not None:
            return raw
    flat = arr.reshape(-1)
    if flat.size and not (flat.min() >= S1615_MIN and flat.max() <= S1615_MAX):  # (a NaN fails too)
        bad = ~np.isfinite(flat) | (flat < S1615_MIN) | (flat > S1615_MAX)
        i = int(np.nonzero(bad)[0][0])
        raise ValueError(f"{name}={flat[i]!r} (element {i}) is out of the s16.15 range; allowed "
                         f"[{S1615_MIN:g}, {S1615_MAX:.5f}]")
    scaled = flat * S1615_SCALE  # exact (power of two)
    out = np.rint(scaled)
    if not np.array_equal(out, scaled):  # (values already on the s16.15 grid have no ties to look at)
        # the host rounds the decimal repr, not the binary value: redo the rare near-ties exactly
        near = np.abs(np.abs(scaled - np.floor(scaled)) - 0.5) < 1e-6
        for i in np.nonzero(near)[0]:
            out[i] = int(round(Decimal(str(float(flat[i]))) * S1615_SCALE))
    return out.astype(np.int32).reshape(arr.shape)  # (in range: integers of [-2**31, 2**31 - 1])


def from_s1615(raw) -> np.ndarray:
    """s16.15 raw -> float64 (exact)."""
    return np.multiply(raw, 1.0 / S1615_SCALE, dtype=np.float64)  # (the same bits as / 2^15, in one pass)


def from_u032(raw) -> np.ndarray:
    """u0.32 raw -> float64 (exact)."""
    return np.asarray(raw, dtype=np.float64) / 2.0 ** 32


# --------------------------------------------------------------------------------------------------
# chip arithmetic (python ints; bit for bit as the ARM code computes it)


def wrap32(x: int) -> int:
    """Two's-complement wrap of an integer to int32."""
    return ((int(x) + 2 ** 31) & 0xFFFFFFFF) - 2 ** 31


def mul_k(a: int, b: int) -> int:
    """accum * accum as GCC's ``mulsa3``: 64-bit product, bits [46:15] (floor, wrap)."""
    return wrap32((int(a) * int(b)) >> 15)


def kdivk(a: int, b: int) -> int:
    """``kdivk(a, b) = (uint32)(((uint64)a << 15) / b)``, reinterpreted as s16.15 (a, b > 0)."""
    if a < 0 or b <= 0:
        raise ValueError(f"kdivk needs a >= 0 and b > 0, got a={a}, b={b}")
    return wrap32(((int(a) << 15) // int(b)) & 0xFFFFFFFF)


def kdivui(a: int, n: int) -> int:
    """``kdivui(a, n) = bitsk(a) / n`` (unsigned integer division, a >= 0)."""
    return int(a) // int(n)


def lif_ceil_accum(raw: int) -> int:
    """``lif_ceil_accum``: integer part, plus 1 if any fractional bit is set."""
    raw = int(raw)
    return (raw >> 15) + (1 if raw & 0x7FFF else 0)


_EXP_HI = (9708, 26389, 71733, 194991, 530041, 1440801, 3916503, 10646160, 28939262, 78665070, 213833830,
           581260615, 1580030169, 4294967296, 11674931555, 31735754293, 86266724208, 234497268814,
           637429664642, 1732713474316, 4710003551159, 12803117065094, 34802480465680, 94602950235157,
           257157480542844, 699026506411923)
_EXPM1_MID = (0, 260218914, 504671961, 734314346, 950043403, 1152702096, 1343082321, 1521927990, 1689937949,
              1847768698, 1996036966, 2135322113, 2266168400, 2389087112, 2504558555, 2613033936)
_EXP_SERIES = (5294, 4293434720, 2081624032)
_M64 = (1 << 64) - 1


def _round64(x: int) -> int:
    r = (x >> 32) & 0xFFFFFFFF
    if (x & 0xFFFFFFFF) >= 0x7FFFFFFF:
        r += 1
    return r


def _scale64(x: int, y: int) -> int:
    return (_round64((x & 0xFFFFFFFF) * y) + ((x >> 32) & 0xFFFFFFFF) * y) & _M64


def _coef_mult(c: int, x: int) -> int:
    return ((c * x) >> 32) & 0xFFFFFFFF


def _exp_series(x: int) -> int:
    tmp = (_EXP_SERIES[1] - _coef_mult(_EXP_SERIES[2], x)) & 0xFFFFFFFF
    tmp = _coef_mult(tmp, x)
    return (tmp + _EXP_SERIES[0]) & 0xFFFFFFFF


def _expi64(n: int) -> int:
    """spinn_common ``__expi64``: e^(n / 2^15) scaled so that e^0 = 2^32 (table + series)."""
    z = n >> 15
    f = n - (z << 15)
    if f > 0:
        z += 1
        f = 32768 - f
        tmp = _EXP_HI[13 + z]
        tmp = (tmp - _scale64(tmp, _EXPM1_MID[f >> 11])) & _M64
        y = ((f & 0x7FF) << 17) & 0xFFFFFFFF
        tmp = (tmp - _scale64(tmp, _exp_series(y))) & _M64
    else:
        tmp = _EXP_HI[13 + z]
    return tmp


def expk(raw: int) -> int:
    """spinn_common ``expk`` on an s16.15 raw value: ``__expi64(n) >> 17`` (truncated), saturating."""
    n = int(raw)
    if n > 363408:
        return 2 ** 31 - 1
    if n < -340695:
        return 0
    return wrap32(_expi64(n) >> 17)


def expulr(raw: int) -> int:
    """spinn_common ``expulr``: e^x as u0.32 raw (``(uint32)__expi64(n)``), saturating."""
    n = int(raw)
    if n > 363408:
        return 2 ** 31 - 1
    if n < -340695:
        return 0
    return _expi64(n) & 0xFFFFFFFF


def decay_s1615(x: int, d: int) -> int:
    """``decay_s1615(x, d) = ((int64)x * d) >> 32`` (floor)."""
    return (int(x) * int(d)) >> 32


def decay_s1615_to_u032(x: int, d: int) -> int:
    """``decay_s1615_to_u032(x, d) = (uint32)(((uint64)x * d) >> 15)`` (truncated, no saturation)."""
    return (((int(x) & _M64) * int(d)) >> 15) & 0xFFFFFFFF


def synapse_constants(tau_raw: int, ts_raw: int) -> tuple[int, int]:
    """(decay, init) u0.32 raw of an exponential synapse (exp_synapse_utils.h ``decay_and_init``)."""
    decay = expulr(-kdivk(ts_raw, tau_raw))
    init = decay_s1615_to_u032(kdivk(tau_raw, ts_raw), U032_ONE - decay)
    return decay, init


def chip_constants(params: dict) -> dict:
    """The per-neuron constants the chip derives from the s16.15 parameters (see the module docstring).

    params: raw int32 arrays (N,) keyed like :data:`NEURON_PARAMS` (``v_init``/``v_rest`` unused).
    Returns arrays keyed like :data:`DERIVED`; identical parameter tuples are computed once."""
    n = len(params["tau_m"])
    out = {k: np.empty(n, dtype=_DERIVED_DTYPES[k]) for k in DERIVED}
    cols = ("time_step", "tau_m", "cm", "tau_refrac", "tau_syn_E", "tau_syn_I")
    keys = np.stack([np.asarray(params[c], dtype=np.int64) for c in cols], axis=1)
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    for u, row in enumerate(uniq):
        step, tau_m, cm, tref, tse, tsi = (int(x) for x in row)
        for name, val in (("time_step", step), ("tau_m", tau_m), ("cm", cm), ("tau_syn_E", tse), ("tau_syn_I", tsi)):
            if val <= 0:
                raise ValueError(f"{name} must be > 0 for the chip's divisions, got raw {val}")
        if tref < 0:
            raise ValueError(f"tau_refrac must be >= 0 ms, got raw {tref}")
        ts = kdivui(step, 1)
        for what, a, b in (("tau_m / cm", tau_m, cm), ("time_step / tau_m", ts, tau_m),
                           ("tau_refrac / time_step", tref, ts), ("time_step / tau_syn_E", ts, tse),
                           ("tau_syn_E / time_step", tse, ts), ("time_step / tau_syn_I", ts, tsi),
                           ("tau_syn_I / time_step", tsi, ts)):
            if (a << 15) // b > 2 ** 31 - 1:
                raise ValueError(f"{what} = {a / b:.6g} does not fit in s16.15 (the chip's kdivk would wrap); "
                                 "allowed < 65536")
        de, ie = synapse_constants(tse, ts)
        di, ii = synapse_constants(tsi, ts)
        vals = {"r_membrane": kdivk(tau_m, cm), "exp_tc": expk(-kdivk(ts, tau_m)),
                "t_refract": lif_ceil_accum(kdivk(tref, ts)), "decay_E": de, "decay_I": di, "init_E": ie,
                "init_I": ii}
        sel = np.asarray(inv).reshape(-1) == u
        for k, v in vals.items():
            out[k][sel] = v
    return out


def weight_shift(max_weight: float) -> int:
    """sPyNNaker's ring-buffer left shift for a maximum expected summed weight (nA):
    ``max(0, ceil(log2 W))``, plus 1 when ``2^shift <= W``; 0 when W <= 0."""
    w = float(max_weight)
    if not np.isfinite(w):
        raise ValueError(f"max_expected_summed_weight={max_weight!r} must be finite")
    if w <= 0:
        return 0
    p = int(math.ceil(max(0.0, math.log2(w))))
    return p + 1 if 2.0 ** p <= w else p


def split_cores(n: int, neurons_per_core: int) -> list[list[int]]:
    """[[lo, hi), ...] slices of a population of ``n`` neurons, at most ``neurons_per_core`` each."""
    return [[lo, min(n, lo + neurons_per_core)] for lo in range(0, n, neurons_per_core)]


def idx_bits(neurons_per_core: int) -> int:
    """Bits of the target index in a synaptic word: ceil(log2(neurons_per_core)) (at least 1)."""
    return max(1, int(math.ceil(math.log2(neurons_per_core))))


def delay_slots(max_delay_ticks: int, neurons_per_core: int) -> int:
    """Ring-buffer delay slots of a target population; refuses delays beyond the per-core limit."""
    limit = 2 ** (MAX_RING_BUFFER_BITS - idx_bits(neurons_per_core) - TYPE_BITS)
    d = max(1, int(max_delay_ticks))
    slots = 1 << int(math.ceil(math.log2(d)))
    if d > limit:
        raise ValueError(f"delay of {d} ticks is out of range; allowed [1, {limit}] ticks at "
                         f"{neurons_per_core} neurons per core (longer delays need delay extensions)")
    return slots


def encode_words(weight_field, delay, syn_type, index, ibits: int, dbits: int) -> np.ndarray:
    """32-bit synaptic words: ``weight << 16 | (delay & mask) << (ibits + 1) | type << ibits | index``."""
    w = np.asarray(weight_field, dtype=np.uint64) & 0xFFFF
    d = np.asarray(delay, dtype=np.uint64) & np.uint64((1 << dbits) - 1)
    t = np.asarray(syn_type, dtype=np.uint64) & 1
    i = np.asarray(index, dtype=np.uint64)
    if np.any(i >= (1 << ibits)):
        raise ValueError(f"target index does not fit in {ibits} index bits")
    if ibits + TYPE_BITS + dbits > 16:
        raise ValueError(f"index ({ibits}), type (1) and delay ({dbits}) bits exceed the 16 low bits of a word")
    return ((w << np.uint64(16)) | (d << np.uint64(ibits + 1)) | (t << np.uint64(ibits)) | i).astype(np.uint32)


def decode_words(words, ibits: int, dbits: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(weight field, delay field, type, index) of synaptic words."""
    w = np.asarray(words, dtype=np.uint32)
    return ((w >> 16).astype(np.int64), ((w >> (ibits + 1)) & ((1 << dbits) - 1)).astype(np.int64),
            ((w >> ibits) & 1).astype(np.int64), (w & ((1 << ibits) - 1)).astype(np.int64))


# --------------------------------------------------------------------------------------------------
# the description


@dataclass
class Description:
    """A loaded or freshly built description: ``manifest`` (JSON-ready dict) and ``arrays`` (name -> ndarray).

    Array names: ``<population>.<parameter>`` for neuron parameters and derived constants,
    ``<projection>.words|rows|blocks`` for synaptic matrices, ``code.grids``, ``readout<k>.*``."""

    manifest: dict
    arrays: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    # ----- accessors
    @property
    def dt(self) -> float:
        """Machine time step (ms)."""
        return self.manifest["time_step_us"] / 1000.0

    @property
    def neurons_per_core(self) -> int:
        """Maximum neurons per core."""
        return int(self.manifest["neurons_per_core"])

    def population(self, name: str) -> dict:
        """The manifest entry of population ``name``."""
        for p in self.manifest["populations"]:
            if p["name"] == name:
                return p
        raise ValueError(f"population {name!r} is not in this description")

    def liquids(self) -> list[str]:
        """Names of the IF_curr_exp populations, in order."""
        return [p["name"] for p in self.manifest["populations"] if p["kind"] == "IF_curr_exp"]

    def incoming(self, post: str) -> list[dict]:
        """Manifest entries of the projections onto population ``post``."""
        return [p for p in self.manifest["projections"] if p["post"] == post]

    def neuron_params(self, pop: str) -> dict:
        """Raw s16.15 parameters (N,) of a liquid population, keyed like :data:`NEURON_PARAMS`."""
        return {k: self.arrays[f"{pop}.{k}"] for k in NEURON_PARAMS}

    def derived(self, pop: str) -> dict:
        """Derived chip constants of a liquid population, keyed like :data:`DERIVED`."""
        return {k: self.arrays[f"{pop}.{k}"] for k in DERIVED}

    def synapse_params(self, pop: str) -> dict:
        """{shifts [exc, inh], max_expected_summed_weight, delay_slots, delay_bits, idx_bits} of a population."""
        return self.population(pop)["synapses"]

    def projection_synapses(self, proj: dict) -> dict:
        """Decoded synapses of a projection: arrays pre, post (population indices), weight_field, delay
        (ticks, from the field: 0 means ``slots``), weight (nA, what the chip adds before ``init``)."""
        sp = self.synapse_params(proj["post"])
        ib, db, slots = sp["idx_bits"], sp["delay_bits"], sp["delay_slots"]
        words = self.arrays[f"{proj['name']}.words"]
        rows = self.arrays[f"{proj['name']}.rows"]
        blocks = self.arrays[f"{proj['name']}.blocks"]
        pre, post, wf, dl = [], [], [], []
        for b in blocks:
            src_core, tgt_core, src_lo, src_hi, tgt_lo, ro = (int(x) for x in b)
            for i in range(src_hi - src_lo):
                a, e = int(rows[ro + i]), int(rows[ro + i + 1])
                if e > a:
                    w, d, _, idx = decode_words(words[a:e], ib, db)
                    pre.append(np.full(e - a, src_lo + i))
                    post.append(tgt_lo + idx)
                    wf.append(w)
                    dl.append(np.where(d == 0, slots, d))
        cat = (lambda xs: np.concatenate(xs) if xs else np.zeros(0, dtype=np.int64))
        wf = cat(wf)
        shift = sp["shifts"][proj["type"]]
        return {"pre": cat(pre), "post": cat(post), "weight_field": wf, "delay": cat(dl),
                "weight": wf * 2.0 ** (shift - 15)}

    # ----- persistence
    def save(self, folder: str | Path) -> Path:
        """Write ``manifest.json``, one ``.npy`` per array and the report into ``folder``; returns it."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        entries = {}
        for name, arr in sorted(self.arrays.items()):
            arr = np.ascontiguousarray(arr)
            fname = f"{name}.npy"
            np.save(folder / fname, arr, allow_pickle=False)
            entries[name] = {"file": fname, "dtype": arr.dtype.str, "shape": list(arr.shape),
                             "sha256": hashlib.sha256(arr.tobytes()).hexdigest(),
                             "bytes": (folder / fname).stat().st_size}
        man = dict(self.manifest)
        man["arrays"] = entries
        (folder / "manifest.json").write_text(json.dumps(man, indent=1, sort_keys=False) + "\n")
        if self.report:
            (folder / "report.json").write_text(json.dumps(self.report, indent=1) + "\n")
            (folder / "report.md").write_text(report_markdown(self.report))
        self.manifest = man
        return folder


class DescriptionError(ValueError):
    """A description that cannot be loaded: the message names the file, field or array at fault."""


def _fail(msg: str):
    raise DescriptionError(f"invalid SpiNNaker description: {msg}")


def _short(x, n: int = 60) -> str:
    """A bounded description of a JSON value for a message (never a huge repr)."""
    if isinstance(x, str):
        return repr(x[:n]) + ("..." if len(x) > n else "")
    if isinstance(x, list):
        return f"a list of {len(x)} items"
    if isinstance(x, dict):
        return f"an object of {len(x)} fields"
    return repr(x)[:n]


def _get(obj: dict, key: str, where: str):
    if key not in obj:
        _fail(f"{where} has no {key!r} field")
    return obj[key]


def _int(obj: dict, key: str, where: str, lo: int, hi: int) -> int:
    v = _get(obj, key, where)
    if type(v) is not int or not lo <= v <= hi:
        _fail(f"{where}: {key}={_short(v)} is out of range; allowed integers in [{lo}, {hi}]")
    return v


def _dict(v, where: str) -> dict:
    if not isinstance(v, dict):
        _fail(f"{where} must be a JSON object, got {_short(v)}")
    return v


def _list(v, where: str, max_len: int) -> list:
    if not isinstance(v, list):
        _fail(f"{where} must be a JSON list, got {_short(v)}")
    if len(v) > max_len:
        _fail(f"{where} has {len(v)} entries; at most {max_len} are accepted")
    return v


def _str(obj: dict, key: str, where: str, choices=None) -> str:
    v = _get(obj, key, where)
    if not isinstance(v, str) or not v or len(v) > MAX_NAME_CHARS:
        _fail(f"{where}: {key}={_short(v)} must be a non-empty string of at most {MAX_NAME_CHARS} characters")
    if choices is not None and v not in choices:
        _fail(f"{where}: {key}={_short(v)} is not one of {list(choices)}")
    return v


def _number(v, where: str, lo: float = -math.inf) -> float:
    if type(v) not in (int, float) or not math.isfinite(v) or v < lo:
        _fail(f"{where}={_short(v)} must be a finite number >= {lo:g}")
    return float(v)


def _check_cores(cores, n: int, npc: int, where: str) -> None:
    """``cores`` must be :func:`split_cores` (n, npc), compared entry by entry (nothing built)."""
    count = -(-n // npc)
    if not isinstance(cores, list) or len(cores) != count:
        _fail(f"{where}: cores {_short(cores)} are not the {npc}-neuron split of {n} neurons ({count} cores)")
    for c, sl in enumerate(cores):
        lo = c * npc
        if not (isinstance(sl, list) and len(sl) == 2 and type(sl[0]) is int and type(sl[1]) is int
                and sl[0] == lo and sl[1] == min(n, lo + npc)):
            _fail(f"{where}: cores[{c}]={_short(sl)} is not [{lo}, {min(n, lo + npc)}], the {npc}-neuron split of "
                  f"{n} neurons")


_ARRAY_FILE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*\.npy")


def _check_manifest(man, arrays: bool) -> dict:
    """Check the manifest's structure, types and limits (nothing is read from disk); ``arrays``: also
    the ``arrays`` section of a saved description. Returns the manifest."""
    _dict(man, "manifest.json")
    if man.get("format") != FORMAT:
        _fail(f"manifest format is {_short(man.get('format'))}, expected {FORMAT!r}")
    if type(man.get("version")) is not int or man["version"] != VERSION:
        _fail(f"manifest version {_short(man.get('version'))} is not supported; this reader reads version {VERSION}")
    for key in ("time_step_us", "neurons_per_core", "populations", "projections") + (("arrays",) if arrays else ()):
        _get(man, key, "manifest")
    _int(man, "time_step_us", "manifest", *TIME_STEP_US_RANGE)
    npc = _int(man, "neurons_per_core", "manifest", 1, 256)
    names: dict[str, dict] = {}
    for i, p in enumerate(_list(man["populations"], "populations", MAX_POPULATIONS)):
        _dict(p, f"populations[{i}]")
        name = _str(p, "name", f"populations[{i}]")
        where = f"population {name!r}"
        if name in names:
            _fail(f"population {name!r} appears twice")
        names[name] = p
        kind = _str(p, "kind", where)
        n = _int(p, "n", where, 1, MAX_NEURONS)
        _check_cores(_get(p, "cores", where), n, npc, where)
        if kind == "IF_curr_exp":
            if not isinstance(p.get("synapses"), dict):
                _fail(f"population {name!r} has no 'synapses' section")
            sp, sw = p["synapses"], f"population {name!r} synapses"
            sh = _get(sp, "shifts", sw)
            if not (isinstance(sh, list) and len(sh) == 2 and all(type(x) is int and 0 <= x <= MAX_SHIFT for x in sh)):
                _fail(f"population {name!r}: shifts={_short(sh)} must be two integers in [0, {MAX_SHIFT}]")
            ib = idx_bits(npc)
            if sp.get("idx_bits") != ib or type(sp.get("idx_bits")) is not int:
                _fail(f"population {name!r}: idx_bits={_short(sp.get('idx_bits'))}, expected {ib}")
            slots = sp.get("delay_slots")
            limit = 2 ** (MAX_RING_BUFFER_BITS - ib - TYPE_BITS)
            if type(slots) is not int or slots < 1 or slots > limit or slots & (slots - 1):
                _fail(f"population {name!r}: delay_slots={_short(slots)} must be a power of two in [1, {limit}]")
            db = int(math.log2(slots))
            if type(sp.get("delay_bits")) is not int or sp["delay_bits"] != db:
                _fail(f"population {name!r}: delay_bits={_short(sp.get('delay_bits'))}, expected {db}")
            mesw = _get(sp, "max_expected_summed_weight", sw)
            if not (isinstance(mesw, list) and len(mesw) == 2):
                _fail(f"population {name!r}: max_expected_summed_weight={_short(mesw)} must be [exc, inh] nA")
            for t, w in enumerate(mesw):
                _number(w, f"population {name!r}: max_expected_summed_weight[{t}]", 0.0)
        elif kind != "SpikeSourceArray":
            _fail(f"population {name!r}: kind {kind!r} is not IF_curr_exp or SpikeSourceArray")
    projs = set()
    for i, pr in enumerate(_list(man["projections"], "projections", MAX_PROJECTIONS)):
        _dict(pr, f"projections[{i}]")
        nm = _str(pr, "name", f"projections[{i}]")
        where = f"projection {nm!r}"
        if nm in projs:
            _fail(f"projection {nm!r} appears twice")
        projs.add(nm)
        pre, post = _str(pr, "pre", where), _str(pr, "post", where)
        if pre not in names or post not in names:
            _fail(f"projection {nm!r}: populations {pre!r} -> {post!r} are not described")
        if names[post]["kind"] != "IF_curr_exp":
            _fail(f"projection {nm!r}: target {post!r} is not an IF_curr_exp population")
        rec = _str(pr, "receptor", where)
        typ = _get(pr, "type", where)
        if rec not in RECEPTORS or type(typ) is not int or typ != RECEPTORS.index(rec):
            _fail(f"projection {nm!r}: receptor {_short(rec)} / type {_short(typ)} inconsistent")
    liquids = [p for p in names.values() if p["kind"] == "IF_curr_exp"]
    noise = man.get("noise")
    if noise is not None:
        for i, e in enumerate(_list(noise, "noise", MAX_POPULATIONS)):
            _dict(e, f"noise[{i}]")
            pop = _str(e, "population", f"noise[{i}]")
            if pop not in names or names[pop]["kind"] != "IF_curr_exp":
                _fail(f"noise[{i}]: population {pop!r} is not a described IF_curr_exp population")
            _int(e, "stdev", f"noise[{i}]", 0, 2 ** 31 - 1)
    ro = man.get("readout")
    if ro:
        _dict(ro, "readout")
        _str(ro, "mode", "readout", ("parallel", "monolithic"))
        nro = _int(ro, "n_readouts", "readout", 1, max(1, len(liquids)))
        _int(ro, "n_outputs", "readout", 1, MAX_READOUT_OUTPUTS)
        total = sum(p["n"] for p in liquids)
        nin = _get(ro, "n_inputs", "readout")
        if not (isinstance(nin, list) and len(nin) == nro):
            _fail(f"readout: n_inputs ({_short(nin)}) must be a list of n_readouts={nro} integers")
        for k, x in enumerate(nin):
            if type(x) is not int or not 1 <= x <= total:
                _fail(f"readout: n_inputs[{k}]={_short(x)} is out of range; allowed integers in [1, {total}] "
                      "(the liquids' neurons)")
    code = man.get("input_code")
    if code:
        _dict(code, "input_code")
        _int(code, "n_groups", "input_code", 1, MAX_INPUT_GROUPS)
        _int(code, "group_size", "input_code", 1, MAX_NEURONS)
    if arrays:
        ents = _dict(man["arrays"], "manifest 'arrays'")
        if len(ents) > MAX_ARRAYS:
            _fail(f"manifest 'arrays' lists {len(ents)} arrays; at most {MAX_ARRAYS} are accepted")
        total_bytes = 0
        for name, ent in ents.items():
            where = f"array {_short(name)}"
            _dict(ent, where)
            fname = _get(ent, "file", where)
            if not (isinstance(fname, str) and _ARRAY_FILE.fullmatch(fname) and ".." not in fname):
                _fail(f"{where}: file {_short(fname)} must be a plain .npy file name inside the description folder "
                      "(no path, no '..')")
            dt = _get(ent, "dtype", where)
            try:
                dtype = np.dtype(dt) if isinstance(dt, str) and len(dt) <= 8 else None
            except TypeError:
                dtype = None
            if dtype is None or dtype.kind not in "biuf" or dtype.fields is not None or dtype.subdtype is not None:
                _fail(f"{where}: dtype {_short(dt)} is not a numeric numpy dtype string (e.g. '<i4')")
            shape = _get(ent, "shape", where)
            if not (isinstance(shape, list) and len(shape) <= 32 and all(type(x) is int and x >= 0 for x in shape)):
                _fail(f"{where}: shape {_short(shape)} must be a list of at most 32 sizes >= 0")
            nbytes = math.prod(shape) * dtype.itemsize
            if nbytes > MAX_ARRAY_BYTES:
                _fail(f"{where}: {shape} {dtype} is {nbytes} bytes; at most {MAX_ARRAY_BYTES} bytes per array")
            total_bytes += nbytes
            if total_bytes > MAX_TOTAL_BYTES:
                _fail(f"the arrays hold more than {MAX_TOTAL_BYTES} bytes (at {where})")
            sha = _get(ent, "sha256", where)
            if not (isinstance(sha, str) and re.fullmatch(r"[0-9a-f]{64}", sha)):
                _fail(f"{where}: sha256 {_short(sha)} is not 64 hexadecimal digits")
            if "bytes" in ent and (type(ent["bytes"]) is not int or ent["bytes"] < 0):
                _fail(f"{where}: bytes={_short(ent['bytes'])} must be an integer >= 0")
    return man


def _read_json(path: Path, what: str):
    """A JSON file of at most MAX_JSON_BYTES, or a DescriptionError."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_JSON_BYTES:
                _fail(f"{what} has {size} bytes; at most {MAX_JSON_BYTES} are accepted")
            raw = f.read(size + 1)
    except OSError as e:
        _fail(f"{what} cannot be read ({type(e).__name__}: {e.strerror})")
    if len(raw) > MAX_JSON_BYTES:
        _fail(f"{what} has more than {MAX_JSON_BYTES} bytes")
    try:
        return json.loads(raw.decode("utf-8"))
    except RecursionError:
        _fail(f"{what} nests too deeply to be read")
    except ValueError as e:  # JSONDecodeError, UnicodeDecodeError, integers beyond Python's digit limit
        _fail(f"{what} is not valid JSON ({str(e)[:200]}); the file is corrupted or truncated")


def _read_array(folder: Path, root: str, name: str, ent: dict, verify_checksums: bool) -> np.ndarray:
    """One array of a checked manifest entry: a plain file inside ``folder`` (``root``: its real path),
    header checked before data."""
    p = folder / ent["file"]
    try:
        inside = os.path.dirname(os.path.realpath(p)) == root
    except (OSError, ValueError):
        inside = False
    if not inside:
        _fail(f"array {name!r}: file {ent['file']} resolves outside the description folder")
    if not p.is_file():
        _fail(f"array {name!r}: file {p.name} is missing")
    size = p.stat().st_size
    if "bytes" in ent and size != ent["bytes"]:
        _fail(f"array {name!r}: file {p.name} has {size} bytes, the manifest says {ent['bytes']} "
              "(truncated or corrupted)")
    try:
        a = read_npy(p, max_bytes=MAX_ARRAY_BYTES, dtype=ent["dtype"], shape=tuple(ent["shape"]), error=ValueError)
    except ValueError as e:
        _fail(f"array {name!r}: {e}")
    if verify_checksums and hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() != ent["sha256"]:
        _fail(f"array {name!r}: SHA-256 checksum mismatch (the data in {p.name} is corrupted)")
    return a


def load(folder: str | Path, verify_checksums: bool = True) -> Description:
    """Read a description folder and validate it (versions, files, checksums, shapes, ranges, words,
    derived constants); raises :class:`DescriptionError` (a ``ValueError``) naming what is wrong.

    The manifest is checked whole (types, ranges, the limits in the module docstring) before any
    array is read; each array's header before its data."""
    folder = Path(folder)
    mpath = folder / "manifest.json"
    if not mpath.is_file():
        _fail(f"{mpath} does not exist")
    man = _check_manifest(_read_json(mpath, "manifest.json"), arrays=True)
    root = os.path.realpath(folder)
    arrays = {name: _read_array(folder, root, name, ent, verify_checksums) for name, ent in man["arrays"].items()}
    report = {}
    rpath = folder / "report.json"
    if rpath.is_file():
        report = _read_json(rpath, "report.json")
        if not isinstance(report, dict):
            _fail("report.json must hold a JSON object")
    d = Description(man, arrays, report)
    validate(d)
    return d


def _need(d: Description, name: str, dtype, shape) -> np.ndarray:
    if name not in d.arrays:
        _fail(f"array {name!r} is missing")
    a = d.arrays[name]
    if not isinstance(a, np.ndarray):
        _fail(f"array {name!r} is a {type(a).__name__}, not an ndarray")
    if a.dtype != np.dtype(dtype):
        _fail(f"array {name!r} has dtype {a.dtype}, expected {np.dtype(dtype)}")
    if shape is not None and tuple(a.shape) != tuple(shape):
        _fail(f"array {name!r} has shape {tuple(a.shape)}, expected {tuple(shape)}")
    return a


def _check_ranges(pop: str, prm: dict) -> None:
    """Every neuron parameter within :data:`PARAM_RANGES` (raw s16.15 compared with the raw bounds)."""
    for k, (lo, hi, unit) in PARAM_RANGES.items():
        a = prm[k]
        bad = (a < int(to_s1615(lo))) | (a > int(to_s1615(hi)))
        if bad.any():
            i = int(np.argmax(bad))
            _fail(f"population {pop!r}: {k}[{i}] = {float(from_s1615(a[i])):.6g} {unit} (raw {int(a[i])}) is out of "
                  f"range; allowed [{lo:g}, {hi:g}] {unit}")


def validate(d: Description) -> Description:
    """Check a description's internal consistency; raises :class:`DescriptionError` naming the problem."""
    man = _check_manifest(d.manifest, arrays=False)
    ts_us = man["time_step_us"]
    for p in man["populations"]:
        n = p["n"]
        if p["kind"] == "IF_curr_exp":
            prm = {k: _need(d, f"{p['name']}.{k}", np.int32, (n,)) for k in NEURON_PARAMS}
            if np.any(prm["time_step"] != to_s1615(ts_us / 1000.0)):
                _fail(f"population {p['name']!r}: time_step differs from the machine time step")
            _check_ranges(p["name"], prm)
            stored = {k: _need(d, f"{p['name']}.{k}", _DERIVED_DTYPES[k], (n,)) for k in DERIVED}
            try:
                again = chip_constants(prm)
            except ValueError as e:
                _fail(f"population {p['name']!r}: {e}")
            for k in DERIVED:
                if not np.array_equal(stored[k], again[k]):
                    i = int(np.nonzero(stored[k] != again[k])[0][0])
                    _fail(f"population {p['name']!r}: derived constant {k}[{i}]={stored[k][i]} differs from the "
                          f"value {again[k][i]} the chip computes from the parameters")
    pops = {p["name"]: p for p in man["populations"]}
    for pr in man["projections"]:
        nm = pr["name"]
        post = pops[pr["post"]]
        words = _need(d, f"{nm}.words", np.uint32, None)
        rows = _need(d, f"{nm}.rows", np.int64, None)
        blocks = _need(d, f"{nm}.blocks", np.int64, None)
        if blocks.ndim != 2 or blocks.shape[1] != 6:
            _fail(f"projection {nm!r}: blocks must be shaped (B, 6), got {blocks.shape}")
        if words.ndim != 1 or rows.ndim != 1:
            _fail(f"projection {nm!r}: words and rows must be 1-D")
        sp = post["synapses"]
        ib, db = sp["idx_bits"], sp["delay_bits"]
        pre_cores, post_cores = pops[pr["pre"]]["cores"], post["cores"]
        if len(blocks) > len(pre_cores) * len(post_cores):
            _fail(f"projection {nm!r}: {len(blocks)} blocks, more than the {len(pre_cores)} x {len(post_cores)} "
                  "core pairs")
        seen_rows = 0
        pairs = set()
        for bi, b in enumerate(blocks):
            sc, tc, slo, shi, tlo, ro = (int(x) for x in b)
            if not (0 <= sc < len(pre_cores) and 0 <= tc < len(post_cores)):
                _fail(f"projection {nm!r} block {bi}: core ({sc}, {tc}) does not exist")
            if (sc, tc) in pairs:
                _fail(f"projection {nm!r} block {bi}: cores ({sc}, {tc}) have a block already")
            pairs.add((sc, tc))
            if [slo, shi] != pre_cores[sc] or tlo != post_cores[tc][0]:
                _fail(f"projection {nm!r} block {bi}: slices do not match cores ({sc}, {tc})")
            if ro != seen_rows or ro + (shi - slo) + 1 > rows.size:
                _fail(f"projection {nm!r} block {bi}: row offset {ro} is inconsistent (truncated rows?)")
            seen_rows = ro + (shi - slo) + 1
            r = rows[ro:ro + (shi - slo) + 1]
            if np.any(np.diff(r) < 0) or r[0] < 0 or r[-1] > words.size:
                _fail(f"projection {nm!r} block {bi}: row pointers are not increasing within the words")
            if r[-1] > r[0]:
                w, dl, t, idx = decode_words(words[r[0]:r[-1]], ib, db)
                if np.any(t != pr["type"]):
                    _fail(f"projection {nm!r} block {bi}: a word's type bit differs from the projection's")
                if np.any(idx >= post_cores[tc][1] - post_cores[tc][0]):
                    _fail(f"projection {nm!r} block {bi}: a word's target index is beyond core {tc}'s slice")
                if np.any(w == 0):
                    _fail(f"projection {nm!r} block {bi}: a word has weight 0 (zero weights are left out)")
        if seen_rows != rows.size:
            _fail(f"projection {nm!r}: {rows.size} row pointers, the blocks use {seen_rows}")
    ro = man.get("readout")
    if ro:
        J = ro["n_outputs"]
        for k in range(ro["n_readouts"]):
            nin = ro["n_inputs"][k]
            _need(d, f"readout{k}.coef", np.int32, (J, nin))
            _need(d, f"readout{k}.intercept", np.int32, (J,))
            _need(d, f"readout{k}.coef_f64", np.float64, (J, nin))
            _need(d, f"readout{k}.intercept_f64", np.float64, (J,))
        for k in ("bias", "range"):
            _need(d, f"readout.{k}", np.int32, (J,))
            _need(d, f"readout.{k}_f64", np.float64, (J,))
    code = man.get("input_code")
    if code:
        _need(d, "code.grids", np.float64, (code["n_groups"], code["group_size"]))
    return d


# --------------------------------------------------------------------------------------------------
# the quantisation report as text


def report_markdown(rep: dict) -> str:
    """The quantisation report (dict from :func:`spinnaker.export.describe`) as Markdown."""
    lines = ["# SpiNNaker export: quantisation report", ""]
    for pop, r in rep.get("populations", {}).items():
        lines.append(f"## {pop}")
        lines.append("")
        lines.append(f"- shifts [exc, inh]: {r['shifts']} (max expected summed weight {r['max_expected_summed_weight']} nA; "
                     f"weight LSB {r['weight_lsb_nA']} nA)")
        lines.append(f"- ring-buffer headroom (worst-case per-tick sum / 0xFFFF): {r['ring_buffer_headroom']}")
        lines.append(f"- delay slots: {r['delay_slots']}")
        lines.append("- parameters that lost precision (max |error|, neurons changed):")
        for k, v in r["parameters"].items():
            lines.append(f"  - {k}: {v['max_abs_error']:.3g} ({v['changed']} of {v['n']})")
        lines.append("- derived constants (chip value, exact value, relative error):")
        for k, v in r["derived"].items():
            lines.append(f"  - {k}: {v['chip']} vs {v['exact']} ({v['rel_error']:.3g})")
        lines.append("")
    lines.append("## Projections")
    lines.append("")
    lines.append("| projection | synapses | became 0 | masked >16 bit | largest relative error | |w| lost (nA) |")
    lines.append("|---|---|---|---|---|---|")
    for name, r in rep.get("projections", {}).items():
        lines.append(f"| {name} | {r['n_synapses']} | {r['n_zero']} | {r['n_masked']} | {r['max_rel_error']:.3g} | "
                     f"{r['abs_weight_lost_nA']:.3g} |")
    if "readouts" in rep:
        lines += ["", "## Readouts (run on the host in float64; s16.15 shown for an on-chip readout)", ""]
        for k, r in rep["readouts"].items():
            lines.append(f"- {k}: coefficients became 0: {r['coef_zero']} of {r['coef_n']}, max |error| {r['coef_max_abs_error']:.3g}")
    lines += ["", "## Bee -> SpiNNaker differences", ""]
    lines += [f"- {s}" for s in rep.get("bee_differences", BEE_DIFFERENCES)]
    return "\n".join(lines) + "\n"
