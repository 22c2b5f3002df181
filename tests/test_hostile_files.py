"""Property-based tests of the readers of files from outside (issue #15 items 8-10).

:func:`lsmarm.thesis_data.load_pickle` and :func:`spinnaker.description.load` get random, mutated and
assembled inputs; each must give a valid result or the reader's own error naming the file or field
(:class:`~lsmarm.thesis_data.AuthorDataError`, :class:`~spinnaker.description.DescriptionError`), never
another exception, a hang or a large allocation: every call is timed, and while this module runs the
address space is limited to HEADROOM above what the process had (Linux ``RLIMIT_AS``), so a large
allocation fails with a MemoryError, which the readers never turn into their own errors. (Where
RLIMIT_AS is not available the memory bound is not enforced here; the explicit tests in
test_thesis_data.py and test_spinnaker_description.py measure traced memory.)
"""

import copy
import gzip
import json
import pickle
import shutil
import struct
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes, arrays

from lsmarm.encoding import baxter_code
from lsmarm.liquid import LiquidSpec
from lsmarm.params import BEE_PARAMS
from lsmarm.thesis_data import AuthorDataError, load_pickle
from spinnaker import description as D
from spinnaker.export import export

MAX_SECONDS = 5.0
HEADROOM = 1 << 30  # bytes of address space the tests may add (the inputs here are a few KB)
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module", autouse=True)
def no_large_allocation():
    """RLIMIT_AS = current address space + HEADROOM while the module runs (restored after)."""
    try:
        import resource

        with open("/proc/self/status") as f:
            vm = int(next(line for line in f if line.startswith("VmSize:")).split()[1]) * 1024
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = vm + HEADROOM
        if hard != resource.RLIM_INFINITY and hard < limit:
            raise ValueError("hard limit too low")
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    except (ImportError, OSError, ValueError, StopIteration):
        yield False
        return
    try:
        yield True
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def test_the_allocation_guard_works(no_large_allocation):
    if not no_large_allocation:
        pytest.skip("RLIMIT_AS is not available here")
    with pytest.raises(MemoryError):
        np.empty(2 * HEADROOM, dtype=np.uint8)  # never touched: only the address space limit refuses it


def _bounded(fn, error, name: str):
    """Run ``fn``: its result, or ``None`` if it raised ``error`` naming ``name``; fails on anything else
    (a MemoryError included) and on more than MAX_SECONDS."""
    t = time.perf_counter()
    try:
        out = fn()
    except error as e:
        assert name in str(e), f"{type(e).__name__} does not name {name!r}: {e}"
        out = None
    dt = time.perf_counter() - t
    assert dt < MAX_SECONDS, f"took {dt:.1f} s"
    return out


# --------------------------------------------------------------------------------------------------
# pickles

_ARRAY_DTYPES = ["<f8", "<f4", "<f2", "<i4", "<i8", ">i4", "|u1", "<u8", "|b1"]
_LEAVES = st.one_of(
    st.integers(-2 ** 63, 2 ** 64 - 1), st.floats(), st.booleans(),
    arrays(st.sampled_from(_ARRAY_DTYPES), array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)),
    st.floats(width=32).map(np.float32), st.integers(-2 ** 31, 2 ** 31 - 1).map(np.int32))
_VALUES = st.recursive(_LEAVES, lambda c: st.one_of(
    st.lists(c, max_size=4), st.lists(c, max_size=4).map(tuple),
    st.tuples(c, st.integers(1, 3)).map(lambda t: [t[0]] * t[1])), max_leaves=12)  # shared references


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return (type(b) is np.ndarray and a.dtype == b.dtype and a.shape == b.shape
                and np.array_equal(a, b, equal_nan=a.dtype.kind == "f") and a.flags.f_contiguous == b.flags.f_contiguous)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and (a == b or (a != a and b != b))


def _accepted(x) -> bool:
    """Only what the restricted unpickler may return: lists/tuples of numeric arrays and numbers."""
    if isinstance(x, (list, tuple)):
        return all(_accepted(v) for v in x)
    if isinstance(x, np.ndarray):
        return x.dtype.kind in "biuf"
    return isinstance(x, (int, float, np.number))


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("hostile")


def _load_bytes(scratch, data: bytes, gz: bool):
    p = scratch / ("x.gzpickle" if gz else "x.pickle")
    p.write_bytes(data)
    v = _bounded(lambda: load_pickle(p), AuthorDataError, str(p))
    assert v is None or _accepted(v)
    return v


@FUZZ
@given(v=_VALUES, protocol=st.integers(0, 4), gz=st.booleans())
def test_valid_pickles_load_as_the_standard_unpickler_loads_them(scratch, v, protocol, gz):
    data = pickle.dumps(v, protocol=protocol)
    ref = pickle.loads(data)  # our own bytes: the standard unpickler is the reference
    got = _load_bytes(scratch, gzip.compress(data) if gz else data, gz)
    assert got is not None and _same(ref, got)


_MUTATION = st.tuples(st.sampled_from(["flip", "delete", "insert", "truncate", "repeat"]),
                      st.integers(0, 10 ** 6), st.integers(1, 8), st.binary(min_size=1, max_size=8))


def _mutate(data: bytes, ops) -> bytes:
    b = bytearray(data)
    for kind, pos, n, junk in ops:
        if not b:
            break
        i = pos % len(b)
        if kind == "flip":
            b[i] = junk[0]
        elif kind == "delete":
            del b[i:i + n]
        elif kind == "insert":
            b[i:i] = junk
        elif kind == "truncate":
            del b[i:]
        else:
            b[i:i] = b[i:i + n] * 3
    return bytes(b)


@FUZZ
@given(v=_VALUES, protocol=st.integers(0, 4), ops=st.lists(_MUTATION, min_size=1, max_size=4),
       where=st.sampled_from(["pickle", "gzip", "gzpickle"]))
def test_mutated_pickles_are_loaded_or_refused_naming_the_file(scratch, v, protocol, ops, where):
    data = pickle.dumps(v, protocol=protocol)
    if where == "pickle":
        _load_bytes(scratch, _mutate(data, ops), False)
    elif where == "gzip":  # the mutated pickle, compressed
        _load_bytes(scratch, gzip.compress(_mutate(data, ops)), True)
    else:  # the compressed stream mutated
        _load_bytes(scratch, _mutate(gzip.compress(data), ops), True)


_ARRAY_BODY = pickle.dumps(np.arange(3.0), protocol=2)[2:-1]
_FRAGMENTS = [
    b"(", b")", b"]", b"l", b"t", b"a", b"e", b"0", b"1", b"2", b"\x85", b"\x86", b"\x87", b"R", b"b", b"\x88",
    b"N", b"K\x00", b"K\x03", b"K\xff", b"J\xff\xff\xff\xff", b"J\x00\x00\x00\x7f", b"G" + struct.pack(">d", 1.5),
    b"q\x00", b"q\x01", b"h\x00", b"h\x01", b"\x94", b"I00\n", b"I01\n", b"F2.5\n", b"S'ab'\n", b"p0\n", b"g0\n",
    b"cnumpy\ndtype\n", b"cnumpy\nndarray\n", b"cnumpy.core.multiarray\n_reconstruct\n",
    b"cnumpy.core.multiarray\nscalar\n", b"c_codecs\nencode\n", b"c__builtin__\nbytes\n", b"cos\nsystem\n",
    b"X\x02\x00\x00\x00f8", b"X\x02\x00\x00\x00O8", b"X\x01\x00\x00\x00<", b"X\x01\x00\x00\x00b",
    b"X\x06\x00\x00\x00latin1", b"C\x08" + bytes(8), b"C\x10" + bytes(16), b"U\x08" + bytes(8), b"}", b"\x8f",
    b"\x8a\x09" + b"\xff" * 9, _ARRAY_BODY, b"\x95" + struct.pack("<Q", 2 ** 40), b"\x8e" + struct.pack("<Q", 2 ** 40),
]


@FUZZ
@given(parts=st.lists(st.sampled_from(_FRAGMENTS), max_size=60), proto=st.booleans())
def test_assembled_opcode_streams_are_loaded_or_refused(scratch, parts, proto):
    _load_bytes(scratch, (b"\x80\x02" if proto else b"") + b"".join(parts) + b".", False)


@FUZZ
@given(data=st.binary(max_size=400), gz=st.booleans())
def test_random_bytes_are_refused_naming_the_file(scratch, data, gz):
    _load_bytes(scratch, data, gz)


# --------------------------------------------------------------------------------------------------
# SpiNNaker descriptions


def _small_spec(n=40, s=150, seed=7):
    """A small signed liquid (several cores at 16 neurons per core, delays of 1-3 ticks)."""
    rng = np.random.default_rng(seed)
    inh = rng.random(n) < 0.2
    pre, post = rng.integers(0, n, s), rng.integers(0, n, s)
    w = rng.uniform(0.5, 5.0, s) * np.where(inh[pre], -1.0, 1.0)
    return LiquidSpec(positions=rng.random((n, 3)), inhibitory=inh, pre=pre, post=post, weight=w,
                      delay=rng.choice([2.0, 4.0, 6.0], s), U=np.zeros(s), D=np.zeros(s), F=np.zeros(s),
                      params=BEE_PARAMS)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A small exported description (liquid, input code, readout) and its manifest."""
    rng = np.random.default_rng(1)
    folder = tmp_path_factory.mktemp("small") / "desc"
    export([_small_spec()], baxter_code(2, 10), [(rng.normal(0, 0.01, (2, 40)), rng.normal(0, 0.1, 2))],
           np.array([0.1, -0.2]), np.array([0.5, 0.6]), folder, neurons_per_core=16)
    return folder, json.loads((folder / "manifest.json").read_text())


def _paths(x, prefix=()):
    """Every path (tuple of keys / indices) into a JSON value."""
    out = [prefix]
    if isinstance(x, dict):
        for k, v in x.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            out += _paths(v, prefix + (i,))
    return out


_JSON_LEAVES = st.one_of(
    st.none(), st.booleans(), st.integers(-2 ** 40, 2 ** 40), st.floats(), st.text(max_size=8),
    st.sampled_from([10 ** 12, -1, 0, 1, 2 ** 31, 2 ** 63, 10 ** 30, 256, 257, 600, 2000, 1.5,
                     "../x.npy", "/etc/passwd", "", "liquid0", "input0", "IF_curr_exp", "SpikeSourceArray",
                     "excitatory", "inhibitory", "monolithic", "<i4", "<f8", "|O", "0" * 64, "liquid0.cm.npy"]))
_JSON = st.recursive(_JSON_LEAVES, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=6), c,
                                                                                       max_size=3), max_leaves=8)


def _apply(man, path, action, value):
    """Replace, delete or duplicate the node at ``path`` (no-op if the path no longer exists)."""
    if not path:
        return value if action == "replace" else man
    node = man
    for key in path[:-1]:
        if isinstance(node, dict) and key in node or isinstance(node, list) and isinstance(key, int) and key < len(node):
            node = node[key]
        else:
            return man
    key = path[-1]
    if not (isinstance(node, dict) and key in node or isinstance(node, list) and isinstance(key, int)
            and key < len(node)):
        return man
    if action == "replace":
        node[key] = value
    elif action == "delete":
        del node[key]
    elif isinstance(node, list):
        node.append(copy.deepcopy(node[key]))
    else:
        node[str(key) + "_"] = copy.deepcopy(node[key])
    return man


@pytest.fixture(scope="module")
def manifest_case(small, tmp_path_factory):
    folder, man = small
    dst = tmp_path_factory.mktemp("manifests") / "desc"
    shutil.copytree(folder, dst)
    return dst, man, _paths(man)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_manifests_are_loaded_or_refused_naming_the_field(manifest_case, data):
    folder, base, paths = manifest_case
    man = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(1, 3))):
        man = _apply(man, data.draw(st.sampled_from(paths)),
                     data.draw(st.sampled_from(["replace", "replace", "delete", "duplicate"])), data.draw(_JSON))
    (folder / "manifest.json").write_text(json.dumps(man))
    d = _bounded(lambda: D.load(folder), D.DescriptionError, "invalid SpiNNaker description")
    if d is not None:  # a loaded description is one the emulator can use
        for pop in d.liquids():
            D.chip_constants(d.neuron_params(pop))
            for pr in d.incoming(pop):
                d.projection_synapses(pr)


@pytest.fixture(scope="module")
def array_case(small, tmp_path_factory):
    """A copy whose manifest has no 'bytes' fields (they are optional), so damaged files reach the reader."""
    folder, man = small
    dst = tmp_path_factory.mktemp("arrays") / "desc"
    shutil.copytree(folder, dst)
    man = copy.deepcopy(man)
    for ent in man["arrays"].values():
        ent.pop("bytes")
    (dst / "manifest.json").write_text(json.dumps(man))
    return dst, sorted(man["arrays"])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), ops=st.lists(_MUTATION, min_size=1, max_size=3), verify=st.booleans())
def test_mutated_arrays_are_loaded_or_refused_naming_the_array(array_case, data, ops, verify):
    folder, names = array_case
    name = data.draw(st.sampled_from(names))
    p = folder / f"{name}.npy"
    good = p.read_bytes()
    # the header (first 128 bytes) is where the interesting damage is: aim half the mutations there
    head = data.draw(st.booleans())
    ops = [(k, pos % 128 if head else pos, n, junk) for k, pos, n, junk in ops]
    p.write_bytes(_mutate(good, ops))
    try:
        _bounded(lambda: D.load(folder, verify_checksums=verify), D.DescriptionError, "invalid SpiNNaker description")
    finally:
        p.write_bytes(good)


def test_the_fuzzed_description_is_valid(small, array_case):
    """The unmutated inputs of the properties above load (so the properties do test refusals of damage)."""
    for folder in (small[0], array_case[0]):
        assert D.load(folder).liquids() == ["liquid0"]
