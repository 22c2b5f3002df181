import gzip
import os
import pickle
import re
import time
import tracemalloc

import numpy as np
import pytest

from lsmarm.thesis_data import (LIMITS, AuthorDataError, PickleLimits, data_root, load_iconip, load_pickle, load_shape,
                                read_npy)


class Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_restricted_unpickler_refuses_code(tmp_path):
    p = tmp_path / "evil.pickle"
    p.write_bytes(pickle.dumps(Evil(), protocol=2))
    with pytest.raises(pickle.UnpicklingError, match="refusing to load"):
        load_pickle(p)
    q = tmp_path / "ok.pickle"
    q.write_bytes(pickle.dumps([np.arange(3.0), 1.5, [2, 3]], protocol=2))
    v = load_pickle(q)
    assert np.array_equal(v[0], np.arange(3.0)) and v[1] == 1.5
    r = tmp_path / "str.pickle"
    r.write_bytes(pickle.dumps(["text"], protocol=2))
    with pytest.raises(pickle.UnpicklingError, match="str is not"):
        load_pickle(r)


def test_missing_root_is_explained(tmp_path, monkeypatch):
    monkeypatch.delenv("LSMARM_AUTHOR_DATA", raising=False)
    with pytest.raises(FileNotFoundError, match="--author-data"):
        data_root()
    with pytest.raises(FileNotFoundError, match="not the author-data folder"):
        data_root(tmp_path)


def test_author_artifacts(author_data):
    from lsmarm.liquid import bee_liquid

    sq = load_shape("square", author_data)
    assert sq.path.shape == (1000, 2) and sq.joints.shape == (1000, 4)
    assert len(sq.readouts) == 5 and sq.readouts[0][0].shape == (4, 600)
    assert np.allclose(sq.bias, [-0.59881723, -0.64028162, 2.04201818, 0.20936447])
    assert sq.seeds[0][:5] == [8504, 6373, 6528, 9820, 4728]
    tri = load_shape("triangle", author_data)
    assert tri.path.shape == (1002, 2)
    # the triangle's liquid 0 is the known reproduction check
    spec = bee_liquid(tri.seeds[0][:5])
    assert int(spec.inhibitory[spec.pre].sum()) == 263
    ic = load_iconip(author_data)
    assert ic["monolithic"][0].shape == (4, 3000) and len(ic["modular"]) == 5


# --------------------------------------------------------------------------------------------------
# hostile pickles (issue #15 item 8): every refusal is an AuthorDataError naming the file


def _write(tmp_path, name, data: bytes):
    p = tmp_path / name
    p.write_bytes(data)
    return p


def _refused(p, pattern, **kw):
    with pytest.raises(AuthorDataError, match=re.escape(str(p)) + ": .*" + pattern) as e:
        load_pickle(p, **kw)
    assert isinstance(e.value, ValueError)  # the chapters' command lines print ValueErrors as messages
    return e.value


def test_shared_reference_bomb_is_refused_quickly(tmp_path):
    a = []
    for _ in range(41):
        a = [a, a]  # 2^41 paths, 42 objects
    data = pickle.dumps(a, protocol=2)
    assert len(data) < 300
    p = _write(tmp_path, "shared.pickle", data)
    t = time.perf_counter()
    _refused(p, "nests deeper than 32 levels")
    # within the depth limit it is the unfolded size that is refused: 2^31 values from 226 bytes
    b = [1.0]
    for _ in range(30):
        b = [b, b]
    _refused(_write(tmp_path, "shared30.pickle", pickle.dumps(b, protocol=2)), "unfolds to more than 16777216")
    assert time.perf_counter() - t < 1.0
    # sharing within the limits loads, and stays shared
    leaf = np.arange(3.0)
    v = load_pickle(_write(tmp_path, "ok.pickle", pickle.dumps([leaf, leaf, (leaf, [1, 2])], protocol=2)))
    assert v[0] is v[1] and v[2][0] is v[0] and np.array_equal(v[0], leaf)


def test_gzip_bomb_is_refused_before_decompressing_past_the_limit(tmp_path):
    member = gzip.compress(b"\0" * (1 << 20))
    p = _write(tmp_path, "bomb.gzpickle", member * 4096)  # about 4 MB on disk, 4 GiB decompressed
    assert 2e6 < p.stat().st_size < 8e6
    t = time.perf_counter()
    tracemalloc.start()
    try:
        _refused(p, "decompresses to more than 16777216 bytes")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < p.stat().st_size + LIMITS.data_bytes + (4 << 20)  # the file + the limit, never GiBs
    assert time.perf_counter() - t < 5.0
    # the compressed size is bounded too: a file over file_bytes is refused without being read
    _refused(p, "more than 1000000", limits=PickleLimits(file_bytes=1_000_000))


def test_deep_nesting_is_refused_with_a_message(tmp_path):
    # 200,000 nested lists (protocol 0: 200,000 MARKs then 200,000 LISTs); the old check recursed
    _refused(_write(tmp_path, "deep.pickle", b"(" * 200_000 + b"l" * 200_000 + b"."), "nests deeper than 32 levels")
    # nested tuples, one opcode per level
    _refused(_write(tmp_path, "deep_tuples.pickle", b"\x80\x02)" + b"\x85" * 200_000 + b"."), "nests deeper")
    ok = b"(" * 31 + b"l" * 31 + b"."
    assert load_pickle(_write(tmp_path, "depth31.pickle", ok)) is not None


def test_opcode_and_object_limits(tmp_path):
    p = _write(tmp_path, "lists.pickle", b"]" * 2000 + b".")
    _refused(p, "more than 1000 opcodes", limits=PickleLimits(ops=1000))
    assert load_pickle(p) == []
    q = _write(tmp_path, "floats.pickle", pickle.dumps([float(i) + 0.5 for i in range(20)], protocol=2))
    _refused(q, "more than 10 objects", limits=PickleLimits(objects=10))
    _refused(_write(tmp_path, "big.pickle", b"]" * 100 + b"."), "larger than 50 bytes",
             limits=PickleLimits(data_bytes=50))


def test_code_and_internal_states_are_refused(tmp_path):
    # a cycle
    c = []
    c.append(c)
    _refused(_write(tmp_path, "cycle.pickle", pickle.dumps(c, protocol=2)), "contains itself")
    # numpy.ndarray called directly would allocate any shape
    _refused(_write(tmp_path, "ndarray.pickle", b"\x80\x02cnumpy\nndarray\nJ\x00\x00\x00\x7f\x85R."),
             "numpy.ndarray itself")
    # a dtype state setting numpy's internal flags (a float dtype marked as holding objects)
    good = pickle.dumps(np.arange(3.0), protocol=2)
    flags = b"J\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00t"
    assert good.count(flags) == 1
    _refused(_write(tmp_path, "flags.pickle", good.replace(flags, flags[:-2] + b"?t")), "dtype state")
    # object arrays, dicts, sets, protocol-5 buffers
    _refused(_write(tmp_path, "obj.pickle", pickle.dumps(np.array([1, "a"], dtype=object), protocol=2)),
             "dtype 'O8' is not accepted")
    _refused(_write(tmp_path, "dict.pickle", pickle.dumps({"a": 1}, protocol=2)), "opcode b'}' is not accepted")
    _refused(_write(tmp_path, "set.pickle", pickle.dumps({1}, protocol=4)), "is not accepted")
    _refused(_write(tmp_path, "p5.pickle", pickle.dumps(np.arange(3.0), protocol=5)), "refusing to load")
    _refused(_write(tmp_path, "none.pickle", pickle.dumps([None], protocol=2)), "NoneType is not")
    _refused(_write(tmp_path, "int.pickle", pickle.dumps([2 ** 70], protocol=2)), "does not fit in 64 bits")


def test_damaged_pickles_name_the_file(tmp_path):
    good = pickle.dumps([np.arange(5.0), (1, 2.5)], protocol=2)
    for cut in (0, 1, 10, len(good) // 2, len(good) - 1):
        _refused(_write(tmp_path, f"cut{cut}.pickle", good[:cut]), "")  # (the message says what broke)
    gz = gzip.compress(good)
    _refused(_write(tmp_path, "cut.gzpickle", gz[: len(gz) // 2]), "corrupted or truncated")
    _refused(_write(tmp_path, "plain.gzpickle", good), "not a readable gzip file")
    assert np.array_equal(load_pickle(_write(tmp_path, "ok.gzpickle", gz))[0], np.arange(5.0))


def test_read_npy_checks_the_header_before_the_data(tmp_path):
    p = tmp_path / "a.npy"
    np.save(p, np.arange(12.0).reshape(3, 4))
    assert np.array_equal(read_npy(p, max_bytes=1000, shape=(None, 4)), np.arange(12.0).reshape(3, 4))
    with pytest.raises(AuthorDataError, match=re.escape(str(p)) + r": shape \(3, 4\), expected \('any', 5\)"):
        read_npy(p, max_bytes=1000, shape=(None, 5))
    with pytest.raises(AuthorDataError, match="96 bytes"):
        read_npy(p, max_bytes=50)
    f = np.asfortranarray(np.arange(6).reshape(2, 3))
    np.save(p, f)
    g = read_npy(p, max_bytes=1000)
    assert np.array_equal(g, f) and g.flags.f_contiguous and g.flags.writeable
    # a header declaring 10^12 elements: refused before anything is allocated
    with open(p, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (10 ** 12,)})
        fh.write(b"\0" * 64)
    with pytest.raises(AuthorDataError, match="8000000000000 bytes"):
        read_npy(p, max_bytes=1 << 30)
    np.save(p, np.arange(100.0))
    p.write_bytes(p.read_bytes()[:-8])
    with pytest.raises(AuthorDataError, match="truncated"):
        read_npy(p, max_bytes=1 << 20)
    np.save(p, np.array([1, "a"], dtype=object), allow_pickle=True)
    with pytest.raises(AuthorDataError, match="not a plain numeric dtype"):
        read_npy(p, max_bytes=1 << 20)
    p.write_bytes(b"not an npy file")
    with pytest.raises(AuthorDataError, match="not a readable .npy"):
        read_npy(p, max_bytes=1 << 20)


def _fake_square(root):
    """A synthetic author folder for the square (the real files' layout and types)."""
    rng = np.random.default_rng(0)
    d = root / "IJCNN2016" / "square"
    d.mkdir(parents=True)
    (d / "liqseeds.gzpickle").write_bytes(gzip.compress(pickle.dumps(
        [rng.integers(0, 10000, 6).astype(np.uint32) for _ in range(2)], protocol=2)))
    for k in range(2):
        for j in ("s0", "s1", "e1", "w1"):
            (d / f"coefficients_residues_{j}_linear{k}.pickle").write_bytes(
                pickle.dumps([rng.normal(0, 0.01, 600), np.float64(0.1)], protocol=0))
    (d / "square.pickle").write_bytes(pickle.dumps(rng.normal(0, 0.1, (1000, 2)), protocol=0))
    np.save(d / "XY_movement_square.npy", rng.normal(0, 1, (1000, 4)))
    np.save(d / "starting_joint_pos.npy", rng.normal(0, 1, 4))
    (d / "bias_0.pickle").write_bytes(pickle.dumps(rng.normal(0, 1, 4), protocol=0))
    (d / "ranges_0.pickle").write_bytes(pickle.dumps([np.float64(x) for x in rng.normal(0, 1, 4)], protocol=0))
    return d


def test_load_shape_names_the_damaged_file(tmp_path):
    d = _fake_square(tmp_path)
    art = load_shape("square", tmp_path)
    assert len(art.readouts) == 2 and art.readouts[1][0].shape == (4, 600) and art.start.shape == (4,)
    bad = d / "coefficients_residues_e1_linear1.pickle"
    good = bad.read_bytes()
    bad.write_bytes(good[: len(good) // 2])
    with pytest.raises(AuthorDataError, match=re.escape(str(bad))):
        load_shape("square", tmp_path)
    bad.write_bytes(pickle.dumps([np.zeros(600)], protocol=2))
    with pytest.raises(AuthorDataError, match=re.escape(str(bad)) + r": a readout must be \[coef"):
        load_shape("square", tmp_path)
    bad.write_bytes(pickle.dumps([np.zeros(599), 0.5], protocol=2))
    with pytest.raises(AuthorDataError, match=re.escape(str(bad)) + ": 599 coefficients"):
        load_shape("square", tmp_path)
    bad.write_bytes(good)
    (d / "bias_0.pickle").write_bytes(pickle.dumps(np.zeros(3), protocol=2))
    with pytest.raises(AuthorDataError, match=r"bias_0.pickle: the bias has shape \(3,\), expected \(4,\)"):
        load_shape("square", tmp_path)
    (d / "bias_0.pickle").write_bytes(pickle.dumps(np.zeros(4), protocol=2))
    np.save(d / "starting_joint_pos.npy", np.zeros(5))
    with pytest.raises(AuthorDataError, match=r"starting_joint_pos.npy: shape \(5,\), expected \(4,\)"):
        load_shape("square", tmp_path)
    np.save(d / "starting_joint_pos.npy", np.zeros(4))
    (d / "liqseeds.gzpickle").write_bytes(gzip.compress(pickle.dumps([np.zeros(5, np.uint32)], protocol=2)))
    with pytest.raises(AuthorDataError, match="liqseeds.gzpickle: liquid 0's seeds must be 6 integers"):
        load_shape("square", tmp_path)


def test_limits_admit_every_author_pickle(author_data):
    """Every pickle of the author folder but the one dict (IJCNN2017's connection list, refused as it always
    was) loads under the default limits and equals what the standard unpickler gives."""
    files = sorted(author_data.rglob("*pickle"))
    spikes = [p for p in files if "training-spikes" in p.parts]
    spikes = sorted(spikes, key=lambda p: p.stat().st_size)[-3:]  # the largest of the 100 similar runs
    files = [p for p in files if "training-spikes" not in p.parts] + spikes
    assert len(files) > 100

    def same(a, b):
        if isinstance(a, np.ndarray):
            return type(b) is np.ndarray and a.dtype == b.dtype and np.array_equal(a, b)
        if isinstance(a, (list, tuple)):
            return type(a) is type(b) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
        return type(a) is type(b) and a == b

    for p in files:
        raw = p.read_bytes()
        ref = pickle.loads(gzip.decompress(raw) if p.suffix == ".gzpickle" else raw, encoding="latin1")
        if isinstance(ref, dict):
            with pytest.raises(AuthorDataError, match="opcode b'd'"):
                load_pickle(p)
            continue
        assert same(ref, load_pickle(p)), p
