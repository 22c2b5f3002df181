"""SpiNNaker description: host conversion, chip constants, words, shifts, delays, loader refusals."""

import json
import shutil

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
