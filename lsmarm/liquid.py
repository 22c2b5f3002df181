"""Liquid structure: the :class:`LiquidSpec` network description, its builders and damage.

A ``LiquidSpec`` is plain data (numpy arrays + parameters + step semantics); every backend simulates
it the same way (the semantics are written down once, in :mod:`lsmarm.params`).

Builders:
- :func:`bee_liquid` re-creates the author's chapter 4-7 liquids bit for bit from their five seeds
  (github ricardodeazambuja/Bee, BEE/src/BEE.c); :func:`bee_constants` gives their per-neuron constants.
- :func:`brian_era_liquid` re-creates the chapter-3 liquid (thesis section 3.2.3; the author's IJCNN2017
  simulation_2DoF_Arm_md.py and lsm_connections_probability.py; stored as output_L_L_RDC2.pickle).
- :func:`maass_liquid` is the general builder for new experiments.

Damage (thesis sections 7.2.2-7.2.5; the author's IJCNN2017-2 DATA-TESTER-*-Decimated_* notebooks) is a
set of pure functions returning masks; a :class:`Damage` bundles them for a backend's ``reset``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from .params import (BEE_PARAMS, BRIAN_ERA_PARAMS, CURRENT_NA, DELAY_MS, STP_TIME_MS, STP_U, VOLTAGE_MV, WEIGHT_NA,
                     ConnectionParams, LIFParams, check_bool, check_delay_rule, check_refractory, check_semantics,
                     delay_steps)

GRID = (20, 5, 6)
N_NEURONS = 600
N_INHIBITORY = 120

SPEC_FORMAT_VERSION = 1


MAX_NEURONS = 1 << 24
"""Neurons per liquid (the native kernel allows 2**28; the project's liquids have 600)."""
POSITION_MAX = 1e6
"""Largest |grid coordinate| of a neuron (grid units)."""


def _array(name: str, value, kind: str) -> np.ndarray:
    """``value`` as a C-contiguous array of ``kind``: "real" (float64 from ints or floats), "index" (int64
    from integers; float indices are refused, not truncated) or "bool" (from bools or 0/1 integers); complex,
    string, object and other dtypes are refused by name."""
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as e:
        raise ValueError(f"{name} must be a numeric array, got {type(value).__name__} ({e})") from None
    k = arr.dtype.kind
    if kind == "real":
        if k not in "iuf":
            raise ValueError(f"{name} must be a real (int or float) array, got dtype {arr.dtype}")
        return np.ascontiguousarray(arr, dtype=np.float64)
    if kind == "index":
        if k not in "iu" and not (arr.size == 0 and k in "fb"):
            raise ValueError(f"{name} must be an integer array of neuron indices, got dtype {arr.dtype}")
        if k == "u" and arr.size and arr.max() > np.iinfo(np.int64).max:
            raise ValueError(f"{name} contains {arr.max()}, not a neuron index")
        return np.ascontiguousarray(arr, dtype=np.int64)
    if k == "b":
        return np.ascontiguousarray(arr, dtype=bool)
    if k in "iu" and (arr.size == 0 or (arr.min() >= 0 and arr.max() <= 1)):
        return np.ascontiguousarray(arr, dtype=bool)
    raise ValueError(f"{name} must be a bool array (or integers 0 / 1), got dtype {arr.dtype}")


def _check_values(name: str, arr: np.ndarray, lo: float, hi: float, unit: str = "") -> None:
    """``ValueError`` naming ``name`` unless every value of the float64 array is in [lo, hi] (NaN never is)."""
    if arr.size == 0 or (arr.min() >= lo and arr.max() <= hi):
        return
    u = f" {unit}" if unit else ""
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN at index {int(np.flatnonzero(np.isnan(arr.ravel()))[0])}")
    bad = np.flatnonzero(~((arr.ravel() >= lo) & (arr.ravel() <= hi)))
    i = int(bad[0])
    raise ValueError(f"{name}[{i}]={float(arr.ravel()[i])!r} is out of range; allowed [{lo:g}, {hi:g}]{u} "
                     f"({bad.size} value(s) outside)")


@dataclass(eq=False)
class LiquidSpec:
    """A liquid of LIF neurons: structure, parameters and step semantics.

    Every field is checked (``ValueError`` naming it, and the allowed range or type):

    - positions: (N, 3) grid coordinates, finite, within [-1e6, 1e6] grid units; 1 <= N <= 2**24.
    - inhibitory: (N,) bool (or integers 0 / 1).
    - pre, post: (S,) synapse end points, integer neuron indices in [0, N - 1] (floats refused, not
      truncated).
    - weight: (S,) real, [-1e5, 1e5] nA, signed (negative from inhibitory neurons); complex refused.
    - delay: (S,) real, [0, 10000] ms (nominal; converted to steps by ``delay_rule``); NaN refused.
    - U, D, F: (S,) Tsodyks-Markram parameters, used when ``stp`` is true: U in [0, 10], D and F in
      [0, 1e5] ms.
    - i_offset, v_reset: optional (N,) per-neuron constants fixed for the liquid: i_offset in
      [-1000, 1000] nA, v_reset in [-1000, params.v_thresh] mV; when None they are drawn per trial from
      the ranges in ``params`` (:func:`trial_constants`).
    - params: a :class:`LIFParams`; semantics: one of ``SEMANTICS``; delay_rule: one of ``DELAY_RULES``;
      stp, v_reset_per_spike (draw a new reset voltage from ``params.v_reset`` at every spike, chapter 3):
      bools; refractory: the ``exact`` semantics' refractoriness, one of ``REFRACTORY_RULES`` ("hold", the
      thesis's text; "brian1.4", what Brian 1.4 ran: :mod:`lsmarm.params`); meta: a dict.
    """

    positions: np.ndarray
    inhibitory: np.ndarray
    pre: np.ndarray
    post: np.ndarray
    weight: np.ndarray
    delay: np.ndarray
    U: np.ndarray
    D: np.ndarray
    F: np.ndarray
    params: LIFParams = BEE_PARAMS
    semantics: str = "bee"
    stp: bool = False
    delay_rule: str = "truncate"
    i_offset: np.ndarray | None = None
    v_reset: np.ndarray | None = None
    v_reset_per_spike: bool = False
    meta: dict = field(default_factory=dict)
    refractory: str = "hold"

    def __post_init__(self) -> None:
        if not isinstance(self.params, LIFParams):
            raise ValueError(f"params must be a LIFParams, got {type(self.params).__name__}")
        p = self.params
        self.inhibitory = _array("inhibitory", self.inhibitory, "bool")
        if self.inhibitory.ndim != 1 or not 1 <= self.inhibitory.shape[0] <= MAX_NEURONS:
            raise ValueError(f"inhibitory must be shaped (N,) with 1 <= N <= {MAX_NEURONS}, got {self.inhibitory.shape}")
        n = self.inhibitory.shape[0]
        self.positions = _array("positions", self.positions, "real")
        if self.positions.shape != (n, 3):
            raise ValueError(f"positions must be shaped ({n}, 3), got {self.positions.shape}")
        _check_values("positions", self.positions, -POSITION_MAX, POSITION_MAX, "grid units")
        self.pre = _array("pre", self.pre, "index")
        if self.pre.ndim != 1:
            raise ValueError(f"pre must be shaped (S,), got {self.pre.shape}")
        s = self.pre.shape[0]
        for name in ("post", "weight", "delay", "U", "D", "F"):
            arr = _array(name, getattr(self, name), "index" if name == "post" else "real")
            if arr.shape != (s,):
                raise ValueError(f"{name} must be shaped ({s},) like pre, got {arr.shape}")
            setattr(self, name, arr)
        for name in ("pre", "post"):
            arr = getattr(self, name)
            if s and (arr.min() < 0 or arr.max() >= n):
                i = int(np.flatnonzero((arr < 0) | (arr >= n))[0])
                raise ValueError(f"{name}[{i}]={arr[i]} is out of range: synapse end points must be neuron indices "
                                 f"in [0, {n - 1}]")
        _check_values("weight", self.weight, *WEIGHT_NA, "nA")
        _check_values("delay", self.delay, *DELAY_MS, "ms")
        _check_values("U", self.U, *STP_U)
        _check_values("D", self.D, *STP_TIME_MS, "ms")
        _check_values("F", self.F, *STP_TIME_MS, "ms")
        for name, lo, hi, unit in (("i_offset", *CURRENT_NA, "nA"), ("v_reset", VOLTAGE_MV[0], p.v_thresh, "mV")):
            arr = getattr(self, name)
            if arr is not None:
                arr = _array(name, arr, "real")
                if arr.shape != (n,):
                    raise ValueError(f"{name} must be shaped ({n},), got {arr.shape}")
                _check_values(name, arr, lo, hi, unit)
                setattr(self, name, arr)
        check_semantics(self.semantics)
        check_delay_rule(self.delay_rule)
        self.stp = check_bool("stp", self.stp)
        self.v_reset_per_spike = check_bool("v_reset_per_spike", self.v_reset_per_spike)
        check_refractory(self.refractory)
        if self.refractory != "hold" and self.semantics != "exact":
            raise ValueError(f"refractory={self.refractory!r} is a rule of the 'exact' semantics, not {self.semantics!r}")
        if not isinstance(self.meta, dict):
            raise ValueError(f"meta must be a dict, got {type(self.meta).__name__}")
        self._freeze()

    _ARRAYS = ("positions", "inhibitory", "pre", "post", "weight", "delay", "U", "D", "F", "i_offset", "v_reset")

    def _freeze(self) -> None:
        """A spec is a value: its arrays are private read-only copies (the caller's stay writeable),
        so simulators may cache what they build from them (lsmarm.backends.native checks identity)."""
        for name in self._ARRAYS:
            arr = getattr(self, name)
            if arr is not None and (arr.flags.writeable or arr.base is not None):
                arr = arr.copy()
                arr.flags.writeable = False
                setattr(self, name, arr)

    def __setstate__(self, state: dict) -> None:
        # unpickled arrays (e.g. in a worker process) come back writeable
        self.__dict__.update(state)
        self._freeze()

    @property
    def n(self) -> int:
        """Number of neurons."""
        return int(self.inhibitory.shape[0])

    @property
    def n_synapses(self) -> int:
        """Number of synapses."""
        return int(self.pre.shape[0])

    @property
    def tau_refrac(self) -> np.ndarray:
        """(N,) refractory period per neuron (ms)."""
        return np.where(self.inhibitory, self.params.tau_refrac_I, self.params.tau_refrac_E)

    def delay_steps(self) -> np.ndarray:
        """(S,) transmission delays in whole steps, by ``delay_rule``."""
        return delay_steps(self.delay, self.params.dt, self.delay_rule)

    def replace(self, **changes) -> "LiquidSpec":
        """A copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)

    def checksum(self) -> str:
        """SHA-256 of the structure and the fixed per-neuron constants (inhibitory flags, the synapse list:
        pre, post, weight as float32, delay, U, D, F; i_offset and v_reset where the spec fixes them), for
        regression tests: a changed draw order of any of them changes it."""
        h = hashlib.sha256()
        arrays = [self.inhibitory.astype("u1"), self.pre.astype("<i8"), self.post.astype("<i8"),
                  self.weight.astype("<f4"), self.delay.astype("<f8"), self.U.astype("<f8"), self.D.astype("<f8"),
                  self.F.astype("<f8")]
        for name in ("i_offset", "v_reset"):
            v = getattr(self, name)
            arrays.append(np.zeros(0) if v is None else np.asarray(v, dtype="<f8"))
        for arr in arrays:
            h.update(str(arr.shape).encode())
            h.update(arr.tobytes())
        return h.hexdigest()

    # ----- persistence -----
    def save(self, path: str | Path) -> Path:
        """Write the spec to one ``.npz`` file (arrays + a JSON header); returns the path."""
        path = Path(path)
        header = {
            "format": "lsmarm.LiquidSpec", "version": SPEC_FORMAT_VERSION,
            "params": dataclasses.asdict(self.params), "semantics": self.semantics, "stp": self.stp,
            "delay_rule": self.delay_rule, "v_reset_per_spike": self.v_reset_per_spike, "meta": self.meta,
        }
        if self.refractory != "hold":  # (files of "hold" specs are unchanged)
            header["refractory"] = self.refractory
        arrays = {k: getattr(self, k) for k in ("positions", "inhibitory", "pre", "post", "weight",
                                                "delay", "U", "D", "F")}
        for k in ("i_offset", "v_reset"):
            if getattr(self, k) is not None:
                arrays[k] = getattr(self, k)
        with open(path, "wb") as f:
            np.savez(f, header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "LiquidSpec":
        """Read a spec written by :meth:`save`; refuses other files with a message naming the file."""
        import zipfile

        try:
            z = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
            raise ValueError(f"{path}: not a LiquidSpec file ({type(e).__name__}: {e})") from None
        with z:
            if "header" not in z:
                raise ValueError(f"{path}: not a LiquidSpec file (no header)")
            try:
                header = json.loads(bytes(z["header"]).decode())
            except (ValueError, UnicodeDecodeError) as e:
                raise ValueError(f"{path}: not a LiquidSpec file (header: {e})") from None
            if not isinstance(header, dict):
                raise ValueError(f"{path}: not a LiquidSpec file (the header is not a JSON object)")
            if header.get("format") != "lsmarm.LiquidSpec" or header.get("version") != SPEC_FORMAT_VERSION:
                raise ValueError(f"{path}: unsupported format {header.get('format')!r} "
                                 f"version {header.get('version')!r}")
            # every value checked by LIFParams and LiquidSpec: their refusal names the file and the field
            try:
                p = header["params"]
                params = LIFParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in p.items()})
                arrays = {k: z[k] for k in z.files if k != "header"}
                return cls(params=params, semantics=header["semantics"], stp=header["stp"],
                           delay_rule=header["delay_rule"], v_reset_per_spike=header["v_reset_per_spike"],
                           meta=header["meta"], refractory=header.get("refractory", "hold"), **arrays)
            except (ValueError, TypeError, KeyError, AttributeError) as e:
                raise ValueError(f"{path}: not a valid LiquidSpec ({type(e).__name__}: {e})") from None


# --------------------------------------------------------------------------------------------------
# per-trial constants


@dataclass(frozen=True)
class TrialConstants:
    """Per-trial neuron constants: initial v (mV), i_offset (nA), v_reset (mV), all (N,)."""

    v_init: np.ndarray
    i_offset: np.ndarray
    v_reset: np.ndarray


def constant_ranges(spec: LiquidSpec) -> list:
    """The (name, (lo, hi)) ranges a trial draws its constants from, in draw order: v_init always, then
    i_offset and v_reset where the spec does not fix them (each an (N,) uniform draw)."""
    p = spec.params
    names = ["v_init"] + [k for k in ("i_offset", "v_reset") if getattr(spec, k) is None]
    return [(k, getattr(p, k)) for k in names]


def constants_from_draws(spec: LiquidSpec, draws: dict) -> TrialConstants:
    """TrialConstants from the rows drawn for :func:`constant_ranges` (name -> (N,)), the spec's fixed
    i_offset / v_reset elsewhere."""
    i_off = draws["i_offset"] if "i_offset" in draws else np.array(spec.i_offset, dtype=np.float64)
    v_res = draws["v_reset"] if "v_reset" in draws else np.array(spec.v_reset, dtype=np.float64)
    return TrialConstants(draws["v_init"], i_off, v_res)


def trial_constants(spec: LiquidSpec, rng: np.random.Generator) -> TrialConstants:
    """Draw the constants a trial starts with: initial v always; i_offset and v_reset where the spec
    does not fix them (:func:`constant_ranges`). Every backend gets them from here (the native one
    through its copy of numpy's generator, the same bits), so the same seed gives the same trial."""
    return constants_from_draws(spec, {k: rng.uniform(lo, hi, spec.n) for k, (lo, hi) in constant_ranges(spec)})


# --------------------------------------------------------------------------------------------------
# geometry


def bee_positions(n: int = N_NEURONS, grid: Sequence[int] = GRID) -> np.ndarray:
    """Bee's grid: index c -> (c % gx, (c // gx) % gy, c // (gx gy)), unit spacing."""
    gx, gy, _ = grid
    c = np.arange(n)
    return np.stack([c % gx, (c // gx) % gy, c // (gx * gy)], axis=1).astype(np.float64)


def brian_era_positions() -> np.ndarray:
    """Chapter 3: neuron n = 30 i + 6 j + k sits at (i - 10, j, k - 3), i < 20, j < 5, k < 6."""
    n = np.arange(N_NEURONS)
    i, j, k = n // 30, (n // 6) % 5, n % 6
    return np.stack([i - 10, j, k - 3], axis=1).astype(np.float64)


def _type_index(pre_inh: np.ndarray, post_inh: np.ndarray) -> np.ndarray:
    """0 EE, 1 EI, 2 IE, 3 II (first letter = pre)."""
    return 2 * pre_inh.astype(np.int64) + post_inh.astype(np.int64)


def _table(conn: ConnectionParams, name: str) -> np.ndarray:
    t = getattr(conn, name)
    return np.array([t["EE"], t["EI"], t["IE"], t["II"]], dtype=np.float64)


# --------------------------------------------------------------------------------------------------
# Bee (chapters 4-7)


def _check_seeds(seeds: Sequence[int], threads: int) -> list[int]:
    seeds = [int(s) for s in seeds]
    if len(seeds) != 5:
        raise ValueError(f"seeds must be 5 integers (Bee streams 0-4), got {len(seeds)}")
    if any(s < 0 or s + threads > 2**32 - 1 for s in seeds):
        raise ValueError(f"seeds must be in [0, 2**32 - 1 - threads], got {seeds}")
    if threads < 1 or N_NEURONS % threads:
        raise ValueError(f"threads={threads} is out of range; allowed a divisor of {N_NEURONS} >= 1")
    return seeds


def bee_shuffle(seed: int) -> np.ndarray:
    """Bee's E/I choice: a Fisher-Yates shuffle of 0..N-1 driven by stream 2 of thread 0.

    The first :data:`N_INHIBITORY` shuffled indices are the inhibitory neurons."""
    rs = np.random.RandomState(seed)
    sh = np.arange(N_NEURONS)
    for i in range(N_NEURONS - 1, 0, -1):
        j = int(rs.random_sample() * (i + 1))
        sh[i], sh[j] = sh[j], sh[i]
    return sh


def bee_liquid(seeds: Sequence[int], threads: int = 5, params: LIFParams = BEE_PARAMS,
               conn: ConnectionParams | None = None) -> LiquidSpec:
    """Re-create one of the author's Bee liquids from its five seeds (github ricardodeazambuja/Bee,
    BEE/src/BEE.c).

    seeds: [R0..R4] (R1 i_offset/v_reset, R2 E/I choice, R3 connections; R0 initial v and R4 noise
    are per-trial). threads: Bee's worker threads (the experiments used 5; the liquid depends on it).
    Returns a ``"bee"`` spec with fixed per-neuron i_offset and v_reset (:func:`bee_constants`).
    """
    seeds = _check_seeds(seeds, threads)
    conn = conn or ConnectionParams()
    pos = bee_positions()
    sh = bee_shuffle(seeds[2])
    inh = np.zeros(N_NEURONS, dtype=bool)
    inh[sh[:N_INHIBITORY]] = True
    # shuffled position i is inhibitory iff i < N_INHIBITORY
    sh_inh = np.arange(N_NEURONS) < N_INHIBITORY
    d2 = ((pos[sh][:, None, :] - pos[sh][None, :, :]) ** 2).sum(-1)
    C = _table(conn, "C")[_type_index(sh_inh[:, None], sh_inh[None, :])]
    A = _table(conn, "A")[_type_index(sh_inh[:, None], sh_inh[None, :])]
    p = C * np.exp(-d2 / conn.lam ** 2)
    p32 = p.astype(np.float32)
    per_thread = N_NEURONS // threads
    pre, post, weight = [], [], []
    for t in range(threads):
        rs = np.random.RandomState(seeds[3] + t)
        for i in range(t * per_thread, (t + 1) * per_thread):
            cand = np.nonzero(p[i] >= conn.cutoff)[0]
            for j in cand:
                u = np.float32(rs.random_sample())
                if u <= p32[i, j]:
                    # Bee: 1e-9 * A * fabs((float)rk_normal(...) * 0.5 + 1): the draw is rounded to float32
                    # before the double arithmetic (BEE/src/BEE.c, the connection builder's weight line)
                    g = float(np.float32(rs.standard_normal()))
                    w = np.float32(A[i, j] * abs(g * conn.weight_sd + 1.0))
                    pre.append(sh[i])
                    post.append(sh[j])
                    weight.append(w)
    s = len(pre)
    i_off, v_res = bee_constants(seeds, threads, params)
    return LiquidSpec(
        positions=pos, inhibitory=inh, pre=np.array(pre), post=np.array(post),
        weight=np.array(weight, dtype=np.float32).astype(np.float64), delay=np.zeros(s),
        U=np.zeros(s), D=np.zeros(s), F=np.zeros(s), params=params, semantics="bee", stp=False,
        i_offset=i_off, v_reset=v_res, meta={"builder": "bee_liquid", "seeds": seeds, "threads": threads},
    )


def bee_constants(seeds: Sequence[int], threads: int = 5, params: LIFParams = BEE_PARAMS):
    """Per-neuron (i_offset nA, v_reset mV) of a Bee liquid: stream 1, thread t's slice of neurons
    [t N/threads, (t+1) N/threads) drawing i_offset then v_reset per neuron (float32)."""
    seeds = _check_seeds(seeds, threads)
    per_thread = N_NEURONS // threads
    i_off = np.empty(N_NEURONS, dtype=np.float32)
    v_res = np.empty(N_NEURONS, dtype=np.float32)
    lo_i, hi_i = params.i_offset
    lo_v, hi_v = params.v_reset
    for t in range(threads):
        rs = np.random.RandomState(seeds[1] + t)
        for n in range(t * per_thread, (t + 1) * per_thread):
            i_off[n] = lo_i + (hi_i - lo_i) * rs.random_sample()
            v_res[n] = lo_v + (hi_v - lo_v) * rs.random_sample()
    return i_off.astype(np.float64), v_res.astype(np.float64)


def bee_initial_v(seed: int, threads: int = 5, params: LIFParams = BEE_PARAMS) -> np.ndarray:
    """Initial membrane voltages (mV) of a Bee trial from stream 0 (thread t's slice, float32)."""
    per_thread = N_NEURONS // threads
    v = np.empty(N_NEURONS, dtype=np.float32)
    lo, hi = params.v_init
    for t in range(threads):
        rs = np.random.RandomState(int(seed) + t)
        for n in range(t * per_thread, (t + 1) * per_thread):
            v[n] = lo + (hi - lo) * rs.random_sample()
    return v.astype(np.float64)


# --------------------------------------------------------------------------------------------------
# Brian era (chapter 3)


def brian_era_liquid(seed: int = 93200, params: LIFParams = BRIAN_ERA_PARAMS,
                     conn: ConnectionParams | None = None, stp: bool = True,
                     delay_rule: str = "truncate", refractory: str = "hold") -> LiquidSpec:
    """Re-create the chapter-3 liquid (thesis section 3.2.3; the author's IJCNN2017 simulation_2DoF_Arm_md.py
    and lsm_connections_probability.py; stored as output_L_L_RDC2.pickle) from its structure seed:
    :func:`brian_era_liquid_loop` bit for bit (tested), in half a second instead of ten.

    The author's builder makes 360,000 pairs of numpy calls on one ``RandomState``: per ordered pair
    (i, j) four legacy Gaussians (U, D, F, W) then one uniform. The legacy Gaussian is the polar method
    on pairs of the stream's doubles (rejecting r2 >= 1 or r2 == 0; it returns f x2 and keeps f x1 for the
    next call), so four Gaussians are two accepted polar pairs and the pair's uniform is the double after
    them. We draw the doubles in one call, find every position's next accepted polar pair by a reversed
    running minimum, walk the pairs' positions (two list look-ups per pair) and compute the Gaussians of
    the accepted synapses only, with the same floating-point operations as numpy's C code.
    Returns an ``"exact"`` spec with STP (``stp``), nominal delays (EE 1.5 ms, others 0.8 ms, ``delay_rule``),
    a reset voltage redrawn at every spike and the refractoriness ``refractory`` (:mod:`lsmarm.params`);
    i_offset is drawn per trial."""
    conn = conn or ConnectionParams()
    rs = np.random.RandomState(int(seed))
    n = N_NEURONS
    pos = brian_era_positions()
    pool = list(range(n))
    inh = np.zeros(n, dtype=bool)
    for _ in range(N_INHIBITORY):
        inh[pool.pop(rs.randint(0, len(pool)))] = True
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    tix = _type_index(inh[:, None], inh[None, :])
    p = _table(conn, "C")[tix] * np.exp(-d2 / conn.lam ** 2)
    pairs = n * n
    draws = rs.random_sample(7 * pairs)  # ~6.1 doubles per pair are used; 7 leaves a margin of ~300 SD
    x = 2.0 * draws - 1.0
    r2 = x[:-1] * x[:-1] + x[1:] * x[1:]
    accepted = (r2 < 1.0) & (r2 != 0.0)
    m = accepted.size
    never = draws.size + 8
    nxt = np.full(m + 4, never, dtype=np.int64)
    cand = np.where(accepted, np.arange(m), never)
    for parity in (0, 1):
        nxt[parity:m:2] = np.minimum.accumulate(cand[parity::2][::-1])[::-1]
    look = nxt.tolist()
    first, second = [0] * pairs, [0] * pairs
    s = 0
    for k in range(pairs):
        a = look[s]
        b = look[a + 2]
        first[k] = a
        second[k] = b
        s = b + 3
    if s > draws.size:
        raise RuntimeError("brian_era_liquid: the stream's margin ran out (cannot happen for 7 doubles per pair)")
    first, second = np.array(first), np.array(second)
    keep = np.flatnonzero(draws[second + 2] <= p.ravel())
    pre, post = keep // n, keep % n

    def polar(at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x1, x2 = x[at], x[at + 1]
        rr = x1 * x1 + x2 * x2
        f = np.sqrt(-2.0 * np.log(rr) / rr)
        return f * x2, f * x1

    z = [*polar(first[keep]), *polar(second[keep])]
    t = tix[pre, post]
    sd = conn.weight_sd
    vals = []
    for name, zk in zip(("U", "D", "F", "A"), z):
        mean = _table(conn, name)
        mean = (np.abs(mean) if name == "A" else mean)[t]
        vals.append(np.abs(mean + (mean * sd) * zk))
    U, D, F, w = vals
    return LiquidSpec(positions=pos, inhibitory=inh, pre=pre, post=post, weight=np.where(inh[pre], -w, w),
                      delay=_table(conn, "delay")[t], U=U, D=D, F=F, params=params, semantics="exact", stp=stp,
                      delay_rule=delay_rule, v_reset_per_spike=True, refractory=refractory,
                      meta={"builder": "brian_era_liquid", "seed": int(seed)})


def brian_era_liquid_loop(seed: int = 93200, params: LIFParams = BRIAN_ERA_PARAMS,
                          conn: ConnectionParams | None = None, stp: bool = True,
                          delay_rule: str = "truncate", refractory: str = "hold") -> LiquidSpec:
    """The readable form of :func:`brian_era_liquid` (the same spec bit for bit, tested; about 10 s): re-create the
    chapter-3 liquid (thesis section 3.2.3; the author's IJCNN2017 simulation_2DoF_Arm_md.py
    and lsm_connections_probability.py) from its structure seed.

    One RandomState: 120 inhibitory neurons popped from [0..599]; then for every ordered pair (i, j)
    in row-major order U, D, F ~ |N(mean, mean/2)|, W ~ |N(A, A/2)| (negative from inhibitory pre)
    and the acceptance number ``random_sample() <= p``, p = C exp(-(D/lambda)^2), no cut-off.
    Returns an ``"exact"`` spec with STP, nominal delays (EE 1.5 ms, others 0.8 ms) and a reset
    voltage redrawn at every spike; i_offset is drawn per trial.
    """
    conn = conn or ConnectionParams()
    rs = np.random.RandomState(int(seed))
    pos = brian_era_positions()
    pool = list(range(N_NEURONS))
    inh = np.zeros(N_NEURONS, dtype=bool)
    for _ in range(N_INHIBITORY):
        inh[pool.pop(rs.randint(0, len(pool)))] = True
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    tix = _type_index(inh[:, None], inh[None, :])
    p = _table(conn, "C")[tix] * np.exp(-d2 / conn.lam ** 2)
    mU, mD, mF, mA = (_table(conn, k) for k in ("U", "D", "F", "A"))
    mA = np.abs(mA)
    sd = conn.weight_sd
    pre, post, U, D, F, W = [], [], [], [], [], []
    normal, sample = rs.normal, rs.random_sample
    for i in range(N_NEURONS):
        pi, ti = p[i], tix[i]
        for j in range(N_NEURONS):
            t = ti[j]
            loc = (mU[t], mD[t], mF[t], mA[t])
            u, d, f, w = np.abs(normal(loc, (loc[0] * sd, loc[1] * sd, loc[2] * sd, loc[3] * sd)))
            if sample() <= pi[j]:
                pre.append(i)
                post.append(j)
                U.append(u)
                D.append(d)
                F.append(f)
                W.append(-w if inh[i] else w)
    pre = np.array(pre)
    post = np.array(post)
    dtab = _table(conn, "delay")
    delay = dtab[_type_index(inh[pre], inh[post])]
    return LiquidSpec(
        positions=pos, inhibitory=inh, pre=pre, post=post, weight=np.array(W), delay=delay,
        U=np.array(U), D=np.array(D), F=np.array(F), params=params, semantics="exact", stp=stp,
        delay_rule=delay_rule, v_reset_per_spike=True, refractory=refractory,
        meta={"builder": "brian_era_liquid", "seed": int(seed)},
    )


# --------------------------------------------------------------------------------------------------
# general builder


def maass_liquid(shape: Sequence[int] = GRID, params: LIFParams = BEE_PARAMS,
                 rng: np.random.Generator | int | None = None, conn: ConnectionParams | None = None,
                 inhibitory_fraction: float = 0.2, semantics: str = "bee", stp: bool = False,
                 fixed_constants: bool = True) -> LiquidSpec:
    """A fresh Maass-2002 liquid on a grid of ``shape`` (grid units), vectorised.

    Every ordered pair (self-pairs included) connects with p = C exp(-(D/lambda)^2) (pairs below
    ``conn.cutoff`` skipped); weights A |1 + weight_sd N(0, 1)|; U, D, F ~ |N(mean, mean/2)|.
    ``fixed_constants`` draws i_offset and v_reset once for the liquid (as Bee does).
    """
    conn = conn or ConnectionParams()
    rng = np.random.default_rng(rng)
    shape = tuple(int(s) for s in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise ValueError(f"shape must be 3 positive integers, got {shape}")
    if not 0.0 <= inhibitory_fraction <= 1.0:
        raise ValueError(f"inhibitory_fraction={inhibitory_fraction} is out of range; allowed [0, 1]")
    check_semantics(semantics)
    n = int(np.prod(shape))
    pos = bee_positions(n, shape)
    inh = np.zeros(n, dtype=bool)
    inh[rng.permutation(n)[: int(round(inhibitory_fraction * n))]] = True
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    tix = _type_index(inh[:, None], inh[None, :])
    p = _table(conn, "C")[tix] * np.exp(-d2 / conn.lam ** 2)
    p[p < conn.cutoff] = 0.0
    pre, post = np.nonzero(rng.random((n, n)) < p)
    t = tix[pre, post]
    s = pre.size
    w = _table(conn, "A")[t] * np.abs(1.0 + conn.weight_sd * rng.standard_normal(s))

    def stp_draw(name):
        m = _table(conn, name)[t]
        return np.abs(m + 0.5 * m * rng.standard_normal(s))

    i_off = rng.uniform(*params.i_offset, n) if fixed_constants else None
    v_res = rng.uniform(*params.v_reset, n) if fixed_constants else None
    return LiquidSpec(
        positions=pos, inhibitory=inh, pre=pre, post=post, weight=w, delay=_table(conn, "delay")[t],
        U=stp_draw("U"), D=stp_draw("D"), F=stp_draw("F"), params=params, semantics=semantics, stp=stp,
        i_offset=i_off, v_reset=v_res, v_reset_per_spike=(semantics == "exact"),
        meta={"builder": "maass_liquid", "shape": list(shape)},
    )


# --------------------------------------------------------------------------------------------------
# damage (chapter 7)


@dataclass(frozen=True)
class Damage:
    """Damage applied to one liquid at ``reset`` without rebuilding it.

    synapse_alive: (S,) bool, False = weight set to 0. neuron_alive: (N,) bool, False = never
    updated, never spikes, filter reads 0. None means intact.
    """

    synapse_alive: np.ndarray | None = None
    neuron_alive: np.ndarray | None = None

    def validate(self, spec: LiquidSpec) -> "Damage":
        """Check the mask shapes against ``spec``; return self."""
        for name, n in (("synapse_alive", spec.n_synapses), ("neuron_alive", spec.n)):
            m = getattr(self, name)
            if m is not None and np.shape(m) != (n,):
                raise ValueError(f"{name} must be shaped ({n},), got {np.shape(m)}")
        return self


def _check_fraction(name: str, value: float) -> float:
    if not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name}={value} is out of range; allowed [0, 1]")
    return float(value)


def drop_synapses(spec: LiquidSpec, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Synapse mask with ``round(fraction * n)`` of the excitatory-pre and, separately, of the
    inhibitory-pre synapses removed at random (chapter 7 connection decimation)."""
    fraction = _check_fraction("fraction", fraction)
    alive = np.ones(spec.n_synapses, dtype=bool)
    from_inh = spec.inhibitory[spec.pre]
    for group in (np.nonzero(~from_inh)[0], np.nonzero(from_inh)[0]):
        k = int(round(fraction * group.size))
        alive[rng.choice(group, size=k, replace=False)] = False
    return alive


def kill_neurons(spec: LiquidSpec, k: int, rng: np.random.Generator) -> np.ndarray:
    """Neuron mask with ``k`` random neurons killed (chapter 7 neuron decimation)."""
    if not 0 <= int(k) <= spec.n:
        raise ValueError(f"k={k} is out of range; allowed [0, {spec.n}]")
    alive = np.ones(spec.n, dtype=bool)
    alive[rng.choice(spec.n, size=int(k), replace=False)] = False
    return alive


def damage_neurons_per_column(specs: Sequence[LiquidSpec], k: int, rng: np.random.Generator) -> list[Damage]:
    """Kill ``k`` neurons in every column (liquid) of an ensemble."""
    return [Damage(neuron_alive=kill_neurons(s, k, rng)) for s in specs]


def damage_one_column(specs: Sequence[LiquidSpec], k: int, rng: np.random.Generator) -> list[Damage]:
    """Kill ``k`` neurons in one randomly chosen column; the others stay intact."""
    c = int(rng.integers(len(specs)))
    return [Damage(neuron_alive=kill_neurons(s, k, rng)) if i == c else Damage() for i, s in enumerate(specs)]


def damage_synapses_per_column(specs: Sequence[LiquidSpec], fraction: float,
                               rng: np.random.Generator) -> list[Damage]:
    """Remove ``fraction`` of each column's E and of its I synapses."""
    return [Damage(synapse_alive=drop_synapses(s, fraction, rng)) for s in specs]


def kill_columns(n_columns: int, d: int, rng: np.random.Generator) -> np.ndarray:
    """(n_columns,) bool mask with ``d`` whole columns disconnected at random."""
    if not 0 <= int(d) < int(n_columns):
        raise ValueError(f"d={d} is out of range; allowed [0, {int(n_columns) - 1}]")
    alive = np.ones(int(n_columns), dtype=bool)
    alive[rng.choice(int(n_columns), size=int(d), replace=False)] = False
    return alive
