"""SpiNNaker description: host conversion, chip constants, words, shifts, delays, loader refusals."""

import json
import shutil
import tracemalloc

import numpy as np
import pytest

from lsmarm.encoding import baxter_code
from lsmarm.liquid import bee_liquid, maass_liquid
from spinnaker import description as D
from spinnaker.export import describe, export

SQUARE0 = [8504, 6373, 6528, 9820, 4728]


@pytest.fixture(scope="module")
def square_spec():
    return bee_liquid(SQUARE0)


@pytest.fixture(scope="module")
def folder(tmp_path_factory, square_spec):
    rng = np.random.default_rng(3)
    out = tmp_path_factory.mktemp("desc") / "square"
    export([square_spec], baxter_code(), [(rng.normal(0, 0.01, (4, 600)), rng.normal(0, 0.1, 4))],
           np.array([0.1, -0.2, 0.3, 0.4]), np.array([0.5, 0.6, 0.7, 0.8]), out)
    return out


def test_host_conversion_half_even_and_range():
    assert D.to_s1615(0.1) == 3277  # FEC DataType.S1615.encode_as_int (half even): 0.1 ms -> 3277/32768
    assert D.to_s1615(2.0) == 65536
    # exact ties go to even, as Decimal rounding does
    assert list(D.to_s1615([0.5 / 32768, 1.5 / 32768, 2.5 / 32768, -0.5 / 32768])) == [0, 2, 2, 0]
    assert D.to_s1615(-65536.0) == -2 ** 31
    with pytest.raises(ValueError, match="s16.15 range"):
        D.to_s1615(65536.0, "v_thresh")
    with pytest.raises(ValueError, match="i_offset"):
        D.to_s1615([1.0, np.nan], "i_offset")


def test_host_conversion_of_large_arrays_takes_the_kernel_pass_with_the_same_values():
    # arrays of 4096 values or more on the s16.15 grid (a trial's noise) convert in one kernel pass; off the
    # grid, with a NaN or out of range, the general rounding and its errors decide, as for small arrays
    from lsmarm import _kernel

    rng = np.random.default_rng(5)
    raw = rng.integers(-2 ** 31, 2 ** 31, size=(70, 600), dtype=np.int64).astype(np.int32)
    raw[0, :3] = [-2 ** 31, 2 ** 31 - 1, 0]
    on = D.from_s1615(raw)
    assert np.array_equal(on, raw.astype(np.float64) / 32768)
    assert np.array_equal(_kernel.spin_grid_s1615(on), raw)
    assert np.array_equal(D.to_s1615(on), raw)
    off = on + 0.25 / 32768  # every value a quarter step off: rounded to the nearest
    assert _kernel.spin_grid_s1615(off) is None
    assert np.array_equal(D.to_s1615(off[1:]), raw[1:])
    ties = np.full(5000, 2.5 / 32768)
    assert _kernel.spin_grid_s1615(ties) is None and (D.to_s1615(ties) == 2).all()
    for bad, name, msg in ((np.nan, "noise", "noise"), (65536.0, "noise", "s16.15 range"), (-np.inf, "noise", "noise")):
        x = on.copy()
        x[3, 7] = bad
        assert _kernel.spin_grid_s1615(x) is None
        with pytest.raises(ValueError, match=msg):
            D.to_s1615(x, name)


def test_chip_constants_match_spinnaker_md_examples():
    ts2, ts1 = int(D.to_s1615(2.0)), int(D.to_s1615(1.0))
    assert D.expk(-D.kdivk(ts2, int(D.to_s1615(30.0)))) == 30655  # 0.935516
    decay, init = D.synapse_constants(int(D.to_s1615(5.0)), ts2)
    assert abs(decay / 2 ** 32 - 0.6703246) < 5e-8
    assert abs(init / 2 ** 32 - 0.8241885) < 5e-8
    assert abs(D.expk(-D.kdivk(ts1, int(D.to_s1615(20.0)))) / 32768 - 0.951233) < 2e-6
    assert D.lif_ceil_accum(D.kdivk(int(D.to_s1615(3.0)), ts2)) == 2
    assert D.lif_ceil_accum(D.kdivk(int(D.to_s1615(2.0)), ts2)) == 1
    # expk of 0 is exactly 1; saturation limits
    assert D.expk(0) == 32768 and D.expk(-340696) == 0 and D.expk(363409) == 2 ** 31 - 1


def test_chip_arithmetic_truncates_and_wraps():
    assert D.mul_k(-1, 1) == -1  # floor of -1/32768, not 0
    assert D.mul_k(3, 32767) == 2
    assert D.mul_k(2 ** 31 - 1, 2 * 32768) == -2  # wraps
    assert D.decay_s1615(-1, 2 ** 31) == -1  # floor
    assert D.wrap32(2 ** 31) == -2 ** 31


def test_weight_shift_rule():
    # sPyNNaker population_vertex.py's rule: max_expected_summed_weight [8, 4] -> shifts [4, 3]
    assert D.weight_shift(8) == 4 and D.weight_shift(4) == 3
    assert D.weight_shift(0.3) == 0 and D.weight_shift(0) == 0 and D.weight_shift(5) == 3


def test_words_roundtrip_and_example():
    # synapse_dynamics_static.py's word layout: w = 0.3 nA, delay 2, shift 4, target 1 -> 0x02660401
    # (idx 8, delay bits 5)
    wf = np.rint(0.3 * 2 ** (15 - 4))
    w = D.encode_words([wf], [2], [0], [1], 8, 5)
    assert int(w[0]) == 0x02660401
    wf2, d, t, i = D.decode_words(w, 8, 5)
    assert (wf2[0], d[0], t[0], i[0]) == (614, 2, 0, 1)


def test_delay_limit():
    assert D.delay_slots(1, 256) == 1 and D.delay_slots(3, 256) == 4 and D.delay_slots(32, 256) == 32
    with pytest.raises(ValueError, match=r"\[1, 32\] ticks"):
        D.delay_slots(33, 256)
    assert D.delay_slots(64, 128) == 64


def test_describe_square(square_spec):
    d = describe([square_spec], baxter_code())
    pop = d.population("liquid0")
    assert pop["cores"] == [[0, 256], [256, 512], [512, 600]]
    sp = pop["synapses"]
    # shifts from the worst-case summed weight, independently recomputed
    inh_pre = square_spec.inhibitory[square_spec.pre]
    we = np.bincount(square_spec.post[~inh_pre], np.abs(square_spec.weight[~inh_pre]), 600)
    wi = np.bincount(square_spec.post[inh_pre], np.abs(square_spec.weight[inh_pre]), 600)
    assert sp["shifts"][1] == D.weight_shift(wi.max())
    assert sp["max_expected_summed_weight"][0] >= we.max() + 104.9
    # every synapse of the spec is in the words with its sign-dropped quantised weight
    syn = d.projection_synapses(d.manifest["projections"][0])
    sel = ~inh_pre
    ref = sorted(zip(square_spec.pre[sel], square_spec.post[sel],
                     np.rint(square_spec.weight[sel] * 2.0 ** (15 - sp["shifts"][0])).astype(int)))
    got = sorted(zip(syn["pre"], syn["post"], syn["weight_field"]))
    assert [tuple(map(int, r)) for r in ref if r[2] > 0] == [tuple(map(int, g)) for g in got]
    assert np.all(syn["delay"] == 1)
    assert d.report["projections"]["input0_exc"]["n_zero"] > 0
    assert d.report["populations"]["liquid0"]["derived"]["exp_tc"]["raw"] == 30655


def test_describe_refuses(square_spec):
    bad = square_spec.replace(weight=-square_spec.weight)
    with pytest.raises(ValueError, match="sign"):
        describe([bad])
    with pytest.raises(ValueError, match="stp"):
        describe([square_spec.replace(stp=True)])
    long = square_spec.replace(delay=np.full(square_spec.n_synapses, 100.0))
    with pytest.raises(ValueError, match="delay of 50 ticks"):
        describe([long])
    with pytest.raises(ValueError, match="neurons_per_core"):
        describe([square_spec], neurons_per_core=300)


def test_neurons_per_core_configurable():
    spec = maass_liquid(rng=1)
    d = describe([spec], neurons_per_core=100)
    assert d.population("liquid0")["cores"][1] == [100, 200]
    assert d.population("liquid0")["synapses"]["idx_bits"] == 7


def test_load_roundtrip(folder):
    d = D.load(folder)
    assert d.manifest["version"] == D.VERSION and d.manifest["time_step_us"] == 2000
    assert (folder / "report.md").read_text().startswith("# SpiNNaker export")
    assert d.arrays["readout0.coef"].dtype == np.int32
    assert "host" in d.manifest["readout"]["note"]


def _copy(folder, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(folder, dst)
    return dst


def test_load_refuses_truncated_array(folder, tmp_path):
    dst = _copy(folder, tmp_path)
    p = dst / "liquid0_exc.words.npy"
    p.write_bytes(p.read_bytes()[:-10])
    with pytest.raises(ValueError, match="liquid0_exc.words.*truncated"):
        D.load(dst)


def test_load_refuses_corrupted_array(folder, tmp_path):
    dst = _copy(folder, tmp_path)
    p = dst / "liquid0.v_thresh.npy"
    b = bytearray(p.read_bytes())
    b[-1] ^= 0x01
    p.write_bytes(bytes(b))
    with pytest.raises(ValueError, match="liquid0.v_thresh.*checksum"):
        D.load(dst)


def test_load_refuses_bad_manifest(folder, tmp_path):
    dst = _copy(folder, tmp_path)
    m = dst / "manifest.json"
    text = m.read_text()
    m.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match="not valid JSON"):
        D.load(dst)
    man = json.loads(text)
    man["version"] = 99
    m.write_text(json.dumps(man))
    with pytest.raises(ValueError, match="version 99"):
        D.load(dst)
    man["version"] = D.VERSION
    man["populations"][0]["synapses"]["shifts"] = [16, 3]
    m.write_text(json.dumps(man))
    with pytest.raises(ValueError, match="shifts"):
        D.load(dst)


def test_load_refuses_inconsistent_derived_constant(folder, tmp_path):
    """A consistent file whose stored exp_TC is not what the chip derives (checksums re-made)."""
    d = D.load(folder)
    d.arrays["liquid0.exp_tc"] = d.arrays["liquid0.exp_tc"].copy()
    d.arrays["liquid0.exp_tc"][5] += 1
    dst = tmp_path / "bad"
    with pytest.raises(ValueError, match="exp_tc"):
        D.validate(d)
    # and the writer does not check: the loader must
    d.save(dst)
    with pytest.raises(ValueError, match=r"exp_tc\[5\]"):
        D.load(dst)


# --------------------------------------------------------------------------------------------------
# hostile descriptions (issue #15 item 9): every refusal a DescriptionError naming the field or file


def _mutated(folder, tmp_path, mutate):
    """A copy of ``folder`` whose manifest went through ``mutate(manifest, copy_folder)``."""
    dst = _copy(folder, tmp_path)
    man = json.loads((dst / "manifest.json").read_text())
    mutate(man, dst)
    (dst / "manifest.json").write_text(json.dumps(man))
    return dst


def _resaved(folder, tmp_path, change):
    """A copy of ``folder`` whose arrays went through ``change(arrays)``, saved with fresh checksums."""
    d = D.load(folder)
    d.arrays = {k: v.copy() for k, v in d.arrays.items()}
    change(d.arrays)
    dst = tmp_path / "resaved"
    d.save(dst)
    return dst


def _peak_bytes(fn):
    tracemalloc.start()
    try:
        fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak


def test_huge_population_is_refused_before_allocating(folder, tmp_path, square_spec):
    dst = _mutated(folder, tmp_path, lambda m, _: m["populations"][0].__setitem__("n", 10 ** 12))

    def load():
        with pytest.raises(D.DescriptionError, match=r"population 'liquid0': n=1000000000000 is out of range; "
                                                     r"allowed integers in \[1, 1048576\]"):
            D.load(dst)

    assert _peak_bytes(load) < 8 << 20
    d = describe([square_spec])  # the in-memory check is the same
    d.manifest["populations"][0]["n"] = 10 ** 12
    assert _peak_bytes(lambda: pytest.raises(D.DescriptionError, D.validate, d)) < 8 << 20
    # an array declared 10^12 long in the manifest: refused before its file is opened
    dst = _mutated(folder, tmp_path / "b", lambda m, _: m["arrays"]["liquid0.cm"].update(shape=[10 ** 12]))
    with pytest.raises(D.DescriptionError, match=r"array 'liquid0.cm': \[1000000000000\] int32 is 4000000000000 "
                                                 r"bytes; at most 268435456"):
        D.load(dst)


@pytest.mark.parametrize("mutate, message", [
    (lambda m, _: m.__setitem__("populations", [1]), r"populations\[0\] must be a JSON object, got 1"),
    (lambda m, _: m["arrays"].__setitem__("liquid0.cm", "liquid0.cm.npy"),
     r"array 'liquid0.cm' must be a JSON object, got 'liquid0.cm.npy'"),
    (lambda m, _: m["readout"].__setitem__("n_inputs", []),
     r"readout: n_inputs \(a list of 0 items\) must be a list of n_readouts=1 integers"),
    (lambda m, _: m["readout"].pop("n_outputs"), r"readout has no 'n_outputs' field"),
    (lambda m, _: m["readout"].__setitem__("n_inputs", ["600"]), r"readout: n_inputs\[0\]='600' is out of range"),
    (lambda m, _: m.__setitem__("populations", {"liquid0": 1}), r"populations must be a JSON list"),
    (lambda m, _: m.__setitem__("time_step_us", 2000.0), r"time_step_us=2000.0 is out of range"),
    (lambda m, _: m["populations"][0].__setitem__("n", "600"), r"population 'liquid0': n='600' is out of range"),
    (lambda m, _: m["populations"][0].__setitem__("name", ["liquid0"]), r"populations\[0\]: name=a list of 1"),
    (lambda m, _: m["populations"][0]["synapses"].__setitem__("delay_slots", "1"), r"delay_slots='1'"),
    (lambda m, _: m["populations"][0]["synapses"].__setitem__("max_expected_summed_weight", [1.0, None]),
     r"max_expected_summed_weight\[1\]=None must be a finite number"),
    (lambda m, _: m["populations"][0].__setitem__("cores", [[0, 256]]), r"cores a list of 1 items are not"),
    (lambda m, _: m["projections"][0].__setitem__("pre", {"x": 1}), r"pre=an object of 1 fields"),
    (lambda m, _: m["projections"][0].__setitem__("type", False), r"receptor 'excitatory' / type False"),
    (lambda m, _: m["projections"].append(dict(m["projections"][0])), r"projection 'liquid0_exc' appears twice"),
    (lambda m, _: m["noise"][0].__setitem__("stdev", -1), r"noise\[0\]: stdev=-1 is out of range"),
    (lambda m, _: m["input_code"].__setitem__("n_groups", None), r"input_code: n_groups=None"),
    (lambda m, _: m["arrays"]["liquid0.cm"].__setitem__("shape", "600"), r"shape '600' must be a list"),
    (lambda m, _: m["arrays"]["liquid0.cm"].__setitem__("dtype", "object"), r"dtype 'object' is not a numeric"),
    (lambda m, _: m["arrays"]["liquid0.cm"].__setitem__("sha256", 7), r"sha256 7 is not 64 hexadecimal"),
])
def test_type_confusion_is_refused_naming_the_field(folder, tmp_path, mutate, message):
    dst = _mutated(folder, tmp_path, mutate)
    with pytest.raises(D.DescriptionError, match=message):
        D.load(dst)


def test_array_files_must_be_inside_the_folder(folder, tmp_path):
    outside = tmp_path / "outside.npy"
    shutil.copy(folder / "liquid0.cm.npy", outside)  # a valid array: refused for where it is, not what
    for name in (str(outside), "../outside.npy", "sub/liquid0.cm.npy", "..", "liquid0.cm.npy\0", ".hidden.npy"):
        dst = _mutated(folder, tmp_path / str(abs(hash(name))),
                       lambda m, _: m["arrays"]["liquid0.cm"].__setitem__("file", name))
        with pytest.raises(D.DescriptionError, match=r"array 'liquid0.cm': file .* must be a plain .npy file name "
                                                     r"inside the description folder"):
            D.load(dst)

    def link(m, dst):
        (dst / "liquid0.cm.npy").unlink()
        (dst / "liquid0.cm.npy").symlink_to(outside)

    with pytest.raises(D.DescriptionError, match="resolves outside the description folder"):
        D.load(_mutated(folder, tmp_path / "link", link))


@pytest.mark.parametrize("param, value, message", [
    ("v_thresh", -2 ** 31,
     r"v_thresh\[0\] = -65536 mV \(raw -2147483648\) is out of range; allowed \[-1000, 1000\] mV"),
    ("v_reset", int(D.to_s1615(2000.0)), r"v_reset\[0\] = 2000 mV .* allowed \[-1000, 1000\] mV"),
    ("v_rest", 2 ** 31 - 1, r"v_rest\[0\] = 65536 mV .* allowed \[-1000, 1000\] mV"),
    ("i_offset", int(D.to_s1615(-5000.0)), r"i_offset\[0\] = -5000 nA .* allowed \[-1000, 1000\] nA"),
    ("cm", 1, r"cm\[0\] = 3.05176e-05 nF \(raw 1\) is out of range; allowed \[0.001, 1000\] nF"),
    ("tau_m", int(D.to_s1615(20000.0)), r"tau_m\[0\] = 20000 ms .* allowed \[0.01, 10000\] ms"),
    ("tau_refrac", -1, r"tau_refrac\[0\] = -3.05176e-05 ms .* allowed \[0, 10000\] ms"),
    ("tau_syn_I", 0, r"tau_syn_I\[0\] = 0 ms .* allowed \[0.01, 10000\] ms"),
])
def test_out_of_range_neuron_parameters_are_refused(folder, tmp_path, param, value, message):
    def change(arrays):
        arrays[f"liquid0.{param}"][0] = value

    with pytest.raises(D.DescriptionError, match=r"population 'liquid0': " + message):
        D.load(_resaved(folder, tmp_path, change))


def test_wrapping_chip_divisions_are_refused(square_spec):
    """In-range parameters whose quotient the chip's kdivk cannot hold (tau_m / cm >= 65536 MOhm)."""
    raw = {k: np.full(1, int(D.to_s1615(v))) for k, v in
           dict(time_step=2.0, tau_m=100.0, cm=0.001, tau_refrac=2.0, tau_syn_E=3.0, tau_syn_I=6.0).items()}
    with pytest.raises(ValueError, match=r"tau_m / cm = 99\d+ does not fit in s16.15"):
        D.chip_constants(raw)
    raw.update(cm=np.full(1, int(D.to_s1615(1.0))), tau_refrac=np.full(1, int(D.to_s1615(9000.0))),
               time_step=np.full(1, int(D.to_s1615(0.1))))
    with pytest.raises(ValueError, match=r"tau_refrac / time_step = 89994.5 does not fit"):
        D.chip_constants(raw)
    bad = square_spec.replace(params=square_spec.params.replace(tau_m=100.0, cm=0.001))
    with pytest.raises(ValueError, match="tau_m / cm"):
        describe([bad])


def test_npy_headers_are_checked_before_the_data(folder, tmp_path):
    def header(m, dst, shape, descr="<i4"):
        with open(dst / "liquid0.cm.npy", "wb") as f:
            np.lib.format.write_array_header_1_0(f, {"descr": descr, "fortran_order": False, "shape": shape})
            f.write(b"\0" * 2400)
        m["arrays"]["liquid0.cm"].pop("bytes")

    dst = _mutated(folder, tmp_path / "a", lambda m, d: header(m, d, (10 ** 12,)))
    assert _peak_bytes(lambda: pytest.raises(D.DescriptionError, D.load, dst)) < 8 << 20
    with pytest.raises(D.DescriptionError, match=r"array 'liquid0.cm': .*liquid0.cm.npy: shape \(1000000000000,\), "
                                                 r"expected \(600,\)"):
        D.load(dst)
    dst = _mutated(folder, tmp_path / "b", lambda m, d: header(m, d, (600,), "<f4"))
    with pytest.raises(D.DescriptionError, match=r"liquid0.cm.npy: dtype <f4, expected <i4"):
        D.load(dst)
    dst = _mutated(folder, tmp_path / "c", lambda m, d: header(m, d, (700,)))
    with pytest.raises(D.DescriptionError, match=r"liquid0.cm.npy: shape \(700,\), expected \(600,\)"):
        D.load(dst)

    def obj(m, dst):
        np.save(dst / "liquid0.cm.npy", np.array([1, "a"], dtype=object), allow_pickle=True)
        m["arrays"]["liquid0.cm"].pop("bytes")

    with pytest.raises(D.DescriptionError, match=r"liquid0.cm.npy: dtype object is not a plain numeric dtype"):
        D.load(_mutated(folder, tmp_path / "d", obj))

    def trunc(m, dst):
        p = dst / "liquid0.cm.npy"
        p.write_bytes(p.read_bytes()[:-4])
        m["arrays"]["liquid0.cm"].pop("bytes")

    with pytest.raises(D.DescriptionError, match=r"liquid0.cm.npy: 2396 data bytes follow the header.*truncated"):
        D.load(_mutated(folder, tmp_path / "e", trunc))

    def junk(m, dst):
        (dst / "liquid0.cm.npy").write_bytes(b"\x93NUMPY\x09\x00garbage")
        m["arrays"]["liquid0.cm"].pop("bytes")

    with pytest.raises(D.DescriptionError, match=r"liquid0.cm.npy: not a readable .npy file"):
        D.load(_mutated(folder, tmp_path / "f", junk))


def test_json_limits(folder, tmp_path):
    dst = _copy(folder, tmp_path)
    (dst / "manifest.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(D.DescriptionError, match="manifest.json nests too deeply"):
        D.load(dst)
    (dst / "manifest.json").write_text('{"version": 1' + " " * (16 << 20) + "}")
    with pytest.raises(D.DescriptionError, match=r"manifest.json has 16777230 bytes; at most 16777216"):
        D.load(dst)
    (dst / "manifest.json").write_text('{"n": ' + "9" * 5000 + "}")
    with pytest.raises(D.DescriptionError, match="manifest.json is not valid JSON"):
        D.load(dst)
    (dst / "manifest.json").write_bytes((folder / "manifest.json").read_bytes())
    (dst / "report.json").write_text("[1, 2]")
    with pytest.raises(D.DescriptionError, match="report.json must hold a JSON object"):
        D.load(dst)


def test_exports_load_unchanged(tmp_path):
    """Every array the loader returns is the exported one bit for bit (dtype, shape, order, writeable),
    for liquids of several sizes and core splits."""
    from lsmarm.encoding import baxter_code as code_of

    rng = np.random.default_rng(5)
    for k, (spec, npc) in enumerate([(maass_liquid(rng=2), 100), (bee_liquid(SQUARE0), 256), (bee_liquid(SQUARE0), 7)]):
        c = code_of()
        ro = [(rng.normal(0, 0.01, (4, spec.n)), rng.normal(0, 0.1, 4))]
        d = describe([spec], c, readouts=ro, bias=np.zeros(4), range_=np.ones(4), neurons_per_core=npc)
        back = export([spec], c, ro, np.zeros(4), np.ones(4), tmp_path / str(k), neurons_per_core=npc)
        assert sorted(back.arrays) == sorted(d.arrays)
        for name, a in d.arrays.items():
            b = back.arrays[name]
            assert b.dtype == a.dtype and b.shape == a.shape and np.array_equal(a, b) and b.flags.writeable, name
