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

Files: ``manifest.json`` (format, version, sections below, and for every array its file, dtype,
shape and SHA-256) and one ``<array>.npy`` per array; ``report.json`` and ``report.md`` hold the
quantisation report. :func:`load` validates all of it and refuses a corrupted or truncated
description with a message naming the problem.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path

import numpy as np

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
    flat = arr.reshape(-1)
    bad = ~np.isfinite(flat) | (flat < S1615_MIN) | (flat > S1615_MAX)
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise ValueError(f"{name}={flat[i]!r} (element {i}) is out of the s16.15 range; allowed "
                         f"[{S1615_MIN:g}, {S1615_MAX:.5f}]")
    scaled = flat * S1615_SCALE  # exact (power of two)
    out = np.rint(scaled)
    # the host rounds the decimal repr, not the binary value: redo the rare near-ties exactly
    near = np.abs(np.abs(scaled - np.floor(scaled)) - 0.5) < 1e-6
    for i in np.nonzero(near)[0]:
        out[i] = int(round(Decimal(str(float(flat[i]))) * S1615_SCALE))
    return out.astype(np.int64).clip(-2 ** 31, 2 ** 31 - 1).astype(np.int32).reshape(arr.shape)


def from_s1615(raw) -> np.ndarray:
    """s16.15 raw -> float64 (exact)."""
    return np.asarray(raw, dtype=np.float64) / S1615_SCALE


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


def load(folder: str | Path, verify_checksums: bool = True) -> Description:
    """Read a description folder and validate it (versions, files, checksums, shapes, ranges, words,
    derived constants); raises :class:`DescriptionError` (a ``ValueError``) naming what is wrong."""
    folder = Path(folder)
    mpath = folder / "manifest.json"
    if not mpath.is_file():
        _fail(f"{mpath} does not exist")
    try:
        man = json.loads(mpath.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        _fail(f"manifest.json is not valid JSON ({e}); the file is corrupted or truncated")
    if not isinstance(man, dict):
        _fail("manifest.json must hold a JSON object")
    if man.get("format") != FORMAT:
        _fail(f"manifest format is {man.get('format')!r}, expected {FORMAT!r}")
    if man.get("version") != VERSION:
        _fail(f"manifest version {man.get('version')!r} is not supported; this reader reads version {VERSION}")
    for key in ("time_step_us", "neurons_per_core", "populations", "projections", "arrays"):
        if key not in man:
            _fail(f"manifest has no {key!r} field")
    arrays = {}
    for name, ent in man["arrays"].items():
        p = folder / ent.get("file", "")
        if not p.is_file():
            _fail(f"array {name!r}: file {p.name} is missing")
        size = p.stat().st_size
        if "bytes" in ent and size != ent["bytes"]:
            _fail(f"array {name!r}: file {p.name} has {size} bytes, the manifest says {ent['bytes']} "
                  "(truncated or corrupted)")
        try:
            a = np.load(p, allow_pickle=False)
        except Exception as e:  # numpy raises ValueError/EOFError/OSError for damaged files
            _fail(f"array {name!r}: {p.name} cannot be read ({type(e).__name__}: {e}); truncated or corrupted")
        if a.dtype.str != ent["dtype"] or list(a.shape) != list(ent["shape"]):
            _fail(f"array {name!r}: dtype/shape {a.dtype.str} {list(a.shape)} differ from the manifest's "
                  f"{ent['dtype']} {ent['shape']}")
        if verify_checksums and hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() != ent["sha256"]:
            _fail(f"array {name!r}: SHA-256 checksum mismatch (the data in {p.name} is corrupted)")
        arrays[name] = a
    report = {}
    rpath = folder / "report.json"
    if rpath.is_file():
        try:
            report = json.loads(rpath.read_text())
        except json.JSONDecodeError as e:
            _fail(f"report.json is not valid JSON ({e})")
    d = Description(man, arrays, report)
    validate(d)
    return d


def _need(d: Description, name: str, dtype, shape) -> np.ndarray:
    if name not in d.arrays:
        _fail(f"array {name!r} is missing")
    a = d.arrays[name]
    if a.dtype != np.dtype(dtype):
        _fail(f"array {name!r} has dtype {a.dtype}, expected {np.dtype(dtype)}")
    if shape is not None and tuple(a.shape) != tuple(shape):
        _fail(f"array {name!r} has shape {tuple(a.shape)}, expected {tuple(shape)}")
    return a


def validate(d: Description) -> Description:
    """Check a description's internal consistency; raises :class:`DescriptionError` naming the problem."""
    man = d.manifest
    ts_us = man["time_step_us"]
    if not isinstance(ts_us, int) or ts_us < 1:
        _fail(f"time_step_us={ts_us!r} must be a whole number of microseconds >= 1")
    npc = man["neurons_per_core"]
    if not isinstance(npc, int) or not 1 <= npc <= 256:
        _fail(f"neurons_per_core={npc!r} is out of range; allowed integers in [1, 256]")
    names = set()
    for p in man["populations"]:
        for k in ("name", "kind", "n", "cores"):
            if k not in p:
                _fail(f"a population has no {k!r} field")
        if p["name"] in names:
            _fail(f"population {p['name']!r} appears twice")
        names.add(p["name"])
        n = p["n"]
        if not isinstance(n, int) or n < 1:
            _fail(f"population {p['name']!r}: n={n!r} must be an integer >= 1")
        if p["cores"] != split_cores(n, npc):
            _fail(f"population {p['name']!r}: cores {p['cores']} are not the {npc}-neuron split of {n} neurons")
        if p["kind"] == "IF_curr_exp":
            prm = {k: _need(d, f"{p['name']}.{k}", np.int32, (n,)) for k in NEURON_PARAMS}
            if np.any(prm["time_step"] != to_s1615(ts_us / 1000.0)):
                _fail(f"population {p['name']!r}: time_step differs from the machine time step")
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
            sp = p.get("synapses")
            if not isinstance(sp, dict):
                _fail(f"population {p['name']!r} has no 'synapses' section")
            sh = sp.get("shifts")
            if not (isinstance(sh, list) and len(sh) == 2 and all(isinstance(s, int) and 0 <= s <= MAX_SHIFT for s in sh)):
                _fail(f"population {p['name']!r}: shifts={sh!r} must be two integers in [0, {MAX_SHIFT}]")
            ib = idx_bits(npc)
            if sp.get("idx_bits") != ib:
                _fail(f"population {p['name']!r}: idx_bits={sp.get('idx_bits')!r}, expected {ib}")
            slots = sp.get("delay_slots")
            limit = 2 ** (MAX_RING_BUFFER_BITS - ib - TYPE_BITS)
            if not isinstance(slots, int) or slots < 1 or slots > limit or slots & (slots - 1):
                _fail(f"population {p['name']!r}: delay_slots={slots!r} must be a power of two in [1, {limit}]")
            if sp.get("delay_bits") != int(math.log2(slots)):
                _fail(f"population {p['name']!r}: delay_bits={sp.get('delay_bits')!r}, expected {int(math.log2(slots))}")
        elif p["kind"] != "SpikeSourceArray":
            _fail(f"population {p['name']!r}: kind {p['kind']!r} is not IF_curr_exp or SpikeSourceArray")
    pops = {p["name"]: p for p in man["populations"]}
    for pr in man["projections"]:
        for k in ("name", "pre", "post", "receptor", "type"):
            if k not in pr:
                _fail(f"a projection has no {k!r} field")
        nm = pr["name"]
        if pr["pre"] not in pops or pr["post"] not in pops:
            _fail(f"projection {nm!r}: populations {pr['pre']!r} -> {pr['post']!r} are not described")
        post = pops[pr["post"]]
        if post["kind"] != "IF_curr_exp":
            _fail(f"projection {nm!r}: target {pr['post']!r} is not an IF_curr_exp population")
        if pr["receptor"] not in RECEPTORS or pr["type"] != RECEPTORS.index(pr["receptor"]):
            _fail(f"projection {nm!r}: receptor {pr['receptor']!r} / type {pr['type']!r} inconsistent")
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
        seen_rows = 0
        for bi, b in enumerate(blocks):
            sc, tc, slo, shi, tlo, ro = (int(x) for x in b)
            if not (0 <= sc < len(pre_cores) and 0 <= tc < len(post_cores)):
                _fail(f"projection {nm!r} block {bi}: core ({sc}, {tc}) does not exist")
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
