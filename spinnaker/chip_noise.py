"""The chip's own noise: spinn_common 7.4.1's mars_kiss64 generator and inverse-CDF Gaussian, as
sPyNNaker 7.4.1's NoisyCurrentSource uses them.

What the chip computes (sPyNNaker 7.4.1 ``neural_modelling/src/neuron/current_sources/
current_source_noisy.h``, ``current_source_noisy_get_offset``): every tick in ``[start, stop)``, for
every neuron of the core that the source is injected into, in ascending neuron order,

    current = mean + stdev * norminv_urt(mars_kiss64_seed(seed))

with ``*`` the plain accum (s16.15) multiply (truncating) and ``seed`` the source's 4-word state
(x, y, z, c) on that core. The draw happens for every neuron of the slice every tick, refractory or
not (``current_source_get_offset`` is called before the state update, neuron_impl_standard.h), so a
core's stream advances by its number of neurons per tick.

- ``mars_kiss64_seed`` (spinn_common ``src/random.c``): x = 314527869 x + 1234567; y ^= y << 5,
  y ^= y >> 7, y ^= y << 22; t = 4294584393 z + c, c = t >> 32, z = t mod 2^32; returns x + y + z
  (all mod 2^32).
- ``norminv_urt(u)`` (``include/normal.h``, ``src/normal.c``): the top 16 bits of ``u`` as a signed
  16-bit p - 1/2 go through ``__norminv_rbits``: a 33-entry table of extreme values, a tail patchwise
  polynomial and a central polynomial, in the ARM DSP instructions SMULBB, SMULWB, SMLAWB (the
  ARM968 has them: ``polynomial.h``'s ``__ARM_FEATURE_DSP`` branch, 32-bit wrapping accumulation);
  the result is an s16.15. We evaluate it once for all 65536 inputs (:func:`norminv_table`).
- Seeds: sPyNNaker's host draws the 4 words from an unseeded ``numpy.random.RandomState`` and
  validates them (``spynnaker/pyNN/utilities/utility_calls.py``, ``create_mars_kiss_seeds``: y = 0
  becomes 13031301, c becomes c mod 698769068 + 1). The exported script instead sets the recorded
  words with ``set_parameters(seed=...)``; :func:`source_seed` derives them from a trial seed and
  validates them the same way.

The stream of one core is generated in lanes: the generator is jumped ahead (x: the affine map's
powers; y: the xorshift's 32 x 32 GF(2) matrix powers; (z, c): the multiply-with-carry is the
multiplicative generator w -> a w mod (a 2^32 - 1) on w = c 2^32 + z) to the start of each lane and
the lanes run side by side in numpy; tests compare it with the step-by-step generator.
"""

from __future__ import annotations

import functools

import numpy as np

_M32 = 0xFFFFFFFF
LCG_A, LCG_C = 314527869, 1234567
MWC_A = 4294584393
MWC_M = MWC_A * (1 << 32) - 1
ARBITRARY_Y = 13031301
MARS_C_MAX = 698769068

# spinn_common 7.4.1 src/normal.c
_LOW_VALUES = (229376, 136628, 131359, 128187, 125892, 124086, 122593, 121318, 120204, 119213, 118321, 117508,
               116762, 116072, 115430, 114830, 114265, 113733, 113229, 112751, 112295, 111860, 111444, 111045,
               110662, 110294, 109939, 109596, 109265, 108945, 108635, 108334, 108042)
_OFFSET = (7200, 6272, 4608, 2048, 0, 0)
_MULTIPLIER = (32, 16, 8, 6, 6, 0)
_LEADING = (98304, 98304, 65536, 65536, 65536, 16, 14, 13, 11, 10, 0)
_POLY = ((489693536, -966086639, 1048652819, -1202555181, 638185482),
         (510971994, -1008958387, 1097593202, -1269255408, 208850025),
         (535062308, -1057614622, 1153468280, -1347876992, 1901851228),
         (562587223, -1113360216, 1217886707, -1442344496, 1417447081),
         (594357355, -1177895230, 1292890733, -1558625637, 896662126),
         (1364524482, 4157352, 893590920, 482307216, -56131990),
         (1594011413, 34197350, 980366094, 540913971, 14157698),
         (2059946197, 130876674, 1126841309, 628910107, -391651081),
         (669410721, 151375990, 657881394, 208981697, -111730420),
         (135763632, 134215538, 347443147, -134393924, 14235314),
         (0, 0, 0, 0, 0))


def _i32(v: int) -> int:
    v &= _M32
    return v - (1 << 32) if v & 0x80000000 else v


def _b16(v: int) -> int:
    """The bottom half-word as a signed 16-bit value (what SMULBB / SMULWB / SMLAWB read)."""
    v &= 0xFFFF
    return v - 0x10000 if v & 0x8000 else v


def _smulbb(x: int, y: int) -> int:
    return _i32(_b16(x) * _b16(y))


def _smulwb(x: int, y: int) -> int:
    return _i32((_i32(x) * _b16(y)) >> 16)


def _smlawb(x: int, y: int, acc: int) -> int:
    return _i32(((_i32(x) * _b16(y)) >> 16) + acc)


def _horner_b(a, x: int) -> int:
    r = a[0]
    for c in a[1:]:
        r = _smlawb(r, x, c)
    return r


def _round_s32(x: int, n: int) -> int:
    c = (x >> (n - 1)) & 1
    return _i32(((x >> n) + c) << n)


def _lo_approx(approx: int, x: int) -> int:
    r = _round_s32(_horner_b(_POLY[approx], x), 15)
    return _i32(_LEADING[approx] + (r >> 16))


def _mid_approx(approx: int, x: int) -> int:
    return _i32(_horner_b(_POLY[approx + 5], x) + _i32(x << 14))


def _tail_approx(approx: int, p: int) -> int:
    p = p - (1 << (14 - approx))
    p = _i32(p << (approx + 1))
    return _lo_approx(9 - approx, p)


def _central_approx(approx: int, p: int) -> int:
    z = _smulbb(p, p) >> 17
    z -= _OFFSET[5 - approx]
    z = _i32(z * _MULTIPLIER[5 - approx])
    z = _i32(z << 1)
    r = _mid_approx(5 - approx, z) >> 16
    r = _i32(r + (_LEADING[10 - approx] << 13))
    return _smulwb(r, p)


def norminv_rbits(x: int) -> int:
    """spinn_common's ``__norminv_rbits``: a signed 16-bit p - 1/2 -> the normal quantile (raw s16.15)."""
    if not -32768 <= x <= 32767:
        raise ValueError(f"x={x} is out of range; allowed [-32768, 32767]")
    neg = x < 0
    if x + 32768 <= 31:
        r = _LOW_VALUES[x + 32768]
    elif 32767 - x + 1 <= 31:
        r = _LOW_VALUES[32767 - x + 1]
    else:
        if x < 0:
            x = -x
        v = 32768 - x
        shift = (31 - (v.bit_length() - 1)) - 17  # __builtin_clz(v) - 17
        r = _tail_approx(shift, v) if shift > 4 else _central_approx(shift + 1, x)
    return -r if neg else r


@functools.lru_cache(maxsize=1)
def norminv_table() -> np.ndarray:
    """(65536,) int32: ``norminv_table()[u >> 16]`` is ``norminv_urt(u)`` (raw s16.15) for a 32-bit ``u``."""
    t = np.array([norminv_rbits(b - 65536 if b >= 32768 else b) for b in range(65536)], dtype=np.int64)
    t.setflags(write=False)
    return t


# --------------------------------------------------------------------------------------------------
# mars_kiss64


def validate_seed(words) -> tuple[int, int, int, int]:
    """sPyNNaker's validation of a 4-word seed (x, y, z, c): y = 0 -> 13031301, c -> c mod 698769068 + 1."""
    w = [int(v) for v in words]
    if len(w) != 4 or any(not 0 <= v <= _M32 for v in w):
        raise ValueError(f"seed={words!r} must be 4 words in [0, 2**32 - 1]")
    if w[1] == 0:
        w[1] = ARBITRARY_Y
    w[3] = w[3] % MARS_C_MAX + 1
    return tuple(w)


def source_seed(seed: int, index: int) -> tuple[int, int, int, int]:
    """The validated 4-word mars_kiss64 seed of noise source ``index`` of a trial of ``seed``
    (SeedSequence([seed, index, "KISS"]) words, then :func:`validate_seed`)."""
    words = np.random.SeedSequence([int(seed) & 0xFFFFFFFFFFFFFFFF, int(index), 0x4B495353]).generate_state(4, np.uint32)
    return validate_seed(words.tolist())


def kiss_sequential(seed, count: int) -> np.ndarray:
    """(count,) uint32 outputs of ``mars_kiss64_seed`` from the 4-word state ``seed``, one step at a time
    (spinn_common src/random.c, line for line; the reference for :func:`kiss_stream`)."""
    x, y, z, c = (int(v) for v in seed)
    out = np.empty(int(count), dtype=np.uint32)
    for i in range(int(count)):
        x = (LCG_A * x + LCG_C) & _M32
        y ^= (y << 5) & _M32
        y ^= y >> 7
        y ^= (y << 22) & _M32
        t = MWC_A * z + c
        c = t >> 32
        z = t & _M32
        out[i] = (x + y + z) & _M32
    return out


def _xorshift_columns() -> list[int]:
    """The xorshift step's GF(2) matrix as 32 column images (column j = the step applied to bit j)."""
    cols = []
    for j in range(32):
        y = 1 << j
        y ^= (y << 5) & _M32
        y ^= y >> 7
        y ^= (y << 22) & _M32
        cols.append(y)
    return cols


def _apply(cols: list[int], v: int) -> int:
    r = 0
    j = 0
    while v:
        if v & 1:
            r ^= cols[j]
        v >>= 1
        j += 1
    return r


def _compose(a: list[int], b: list[int]) -> list[int]:
    """Columns of A B (apply B first)."""
    return [_apply(a, c) for c in b]


def kiss_stream(seed, count: int, lane: int = 128) -> np.ndarray:
    """(count,) uint32: the same outputs as :func:`kiss_sequential`, generated in lanes of ``lane`` steps."""
    return kiss_streams([seed], count, lane)[0]


def kiss_streams(seeds, count: int, lane: int = 128) -> np.ndarray:
    """(len(seeds), count) uint32: :func:`kiss_stream` of every 4-word state in ``seeds``, side by side."""
    count = int(count)
    if count < 0:
        raise ValueError(f"count={count} is out of range; allowed [0, inf)")
    lane = max(1, min(int(lane), count or 1))
    n_lanes = max(1, -(-count // lane))
    x, y, z, c = _lane_starts(seeds, n_lanes, lane)
    m = np.uint64(_M32)
    out = np.empty((lane, x.shape[0]), dtype=np.uint32)
    a, ci, mwc = np.uint64(LCG_A), np.uint64(LCG_C), np.uint64(MWC_A)
    s5, s7, s16, s22, s32 = np.uint64(5), np.uint64(7), np.uint64(16), np.uint64(22), np.uint64(32)
    lo16 = np.uint64(0xFFFF)
    for i in range(lane):
        x = (a * x + ci) & m
        y ^= (y << s5) & m
        y ^= y >> s7
        y ^= (y << s22) & m
        # t = a z + c exceeds 64 bits: split z into 16-bit halves
        lo = mwc * (z & lo16) + c              # < 2^48 + 2^30
        hi = mwc * (z >> s16)                  # < 2^48
        t_lo = (lo & m) + ((hi & lo16) << s16)
        z = t_lo & m
        c = (lo >> s32) + (hi >> s16) + (t_lo >> s32)
        out[i] = x + y + z                     # the uint32 store keeps the low 32 bits
    # out[i, stream * n_lanes + j] is step j * lane + i of the stream
    out = out.reshape(lane, len(seeds), n_lanes).transpose(1, 2, 0).reshape(len(seeds), -1)
    return out[:, :count]


def _seed_words(seeds) -> np.ndarray:
    """(len(seeds), 4) uint64: the 4-word states (x, y, z, c)."""
    return np.array([[int(v) for v in sd] for sd in seeds], dtype=np.uint64).reshape(-1, 4)


def kiss_block(seeds, count: int) -> np.ndarray:
    """(len(seeds), count) uint32: the same outputs as :func:`kiss_streams`, from the kernel's loop of the C
    source (``lsmarm._kernel.spin_kiss``)."""
    from lsmarm import _kernel

    count = int(count)
    if count < 0:
        raise ValueError(f"count={count} is out of range; allowed [0, inf)")
    st = _seed_words(seeds)
    return _kernel.spin_kiss(st, count)


def _lane_starts(seeds, n_lanes: int, lane: int):
    """(x, y, z, c) uint64 arrays (streams x lanes, stream-major): lane j of a stream starts j * lane steps
    after its seed. Built by doubling: the lanes known so far are jumped ahead by their count x lane."""
    st = _seed_words(seeds)
    X, Y = st[:, :1].copy(), st[:, 1:2].copy()
    W = np.array([[(int(sd[3]) << 32) + int(sd[2])] for sd in seeds], dtype=object).reshape(-1, 1)
    m = np.uint64(_M32)
    have = 1
    while have < n_lanes:
        k = min(have, n_lanes - have)
        A, C, cols, pw = _jump_params(lane * have)
        x = (np.uint64(A) * X[:, :k] + np.uint64(C)) & m
        y = np.zeros_like(Y[:, :k])
        for j, col in enumerate(cols):
            y ^= np.where((Y[:, :k] >> np.uint64(j)) & np.uint64(1), np.uint64(col), np.uint64(0))
        w = (W[:, :k] * pw) % MWC_M
        X, Y, W = np.hstack([X, x]), np.hstack([Y, y]), np.hstack([W, w])
        have += k
    z = np.array([int(v) & _M32 for v in W.reshape(-1)], dtype=np.uint64)
    c = np.array([int(v) >> 32 for v in W.reshape(-1)], dtype=np.uint64)
    return X.reshape(-1), Y.reshape(-1), z, c


def kiss_jump(seed, n: int) -> tuple[int, int, int, int]:
    """The 4-word state after ``n`` steps of ``mars_kiss64_seed`` from ``seed``."""
    A, C, cols, pw = _jump_params(int(n))
    x, y, z, c = (int(v) for v in seed)
    w = (pw * ((c << 32) + z)) % MWC_M
    return (A * x + C) & _M32, _apply(cols, y), w & _M32, w >> 32


@functools.lru_cache(maxsize=64)
def _jump_params(n: int) -> tuple[int, int, tuple, int]:
    """The jump of ``n`` steps: x -> A x + C (mod 2^32), y -> the xorshift matrix's n-th power (32 column
    images), w = c 2^32 + z -> pw w mod (a 2^32 - 1)."""
    A, C = 1, 0
    pa, pc = LCG_A, LCG_C
    k = n
    while k:
        if k & 1:
            A, C = (pa * A) & _M32, (pa * C + pc) & _M32
        pa, pc = (pa * pa) & _M32, (pa * pc + pc) & _M32
        k >>= 1
    res = [1 << j for j in range(32)]
    base = _xorshift_columns()
    k = n
    while k:
        if k & 1:
            res = _compose(base, res)
        base = _compose(base, base)
        k >>= 1
    return A, C, tuple(res), pow(MWC_A, n, MWC_M)


def population_currents(seeds, ticks: int, sizes, mean_raw: int, stdev_raw: int) -> np.ndarray:
    """(ticks, sum of sizes) int32: :func:`core_currents` side by side (the cores' slices in order), made in the
    kernel (``lsmarm._kernel.spin_chip_noise``: the same draws, table and arithmetic)."""
    from lsmarm import _kernel

    sizes = [int(n) for n in sizes]
    if len(seeds) != len(sizes):
        raise ValueError(f"seeds must hold one state per core ({len(sizes)}), got {len(seeds)}")
    st = _seed_words(seeds)
    return _kernel.spin_chip_noise(st, int(ticks), sizes, int(mean_raw), int(stdev_raw), norminv_table())


def core_currents(seeds, ticks: int, sizes, mean_raw: int, stdev_raw: int) -> list[np.ndarray]:
    """Per core c, (ticks, sizes[c]) int32: the NoisyCurrentSource currents of the core's slice from its
    4-word state ``seeds[c]``, raw s16.15: ``mean + mul_k(stdev, norminv_urt(kiss))``, one draw per neuron
    per tick in neuron order (the core's stream is row-major in (tick, neuron))."""
    sizes = [int(n) for n in sizes]
    if len(seeds) != len(sizes):
        raise ValueError(f"seeds must hold one state per core ({len(sizes)}), got {len(seeds)}")
    u = kiss_block(seeds, int(ticks) * max(sizes, default=0))
    tab = norminv_table()
    out = []
    for c, n in enumerate(sizes):
        z = tab[u[c, : int(ticks) * n] >> 16]
        cur = ((int(stdev_raw) * z) >> 15) + int(mean_raw)
        out.append(cur.reshape(int(ticks), n).astype(np.int32))  # int64 -> int32 keeps the low bits: the wrap
    return out


__all__ = ["core_currents", "population_currents", "kiss_block", "kiss_jump", "kiss_sequential", "kiss_stream", "kiss_streams", "norminv_rbits", "norminv_table", "source_seed",
           "validate_seed"]
