import numpy as np
import pytest

from lsmarm.liquid import (Damage, LiquidSpec, bee_constants, bee_liquid, damage_one_column, drop_synapses,
                           kill_columns, kill_neurons, maass_liquid, trial_constants)


def test_bee_triangle_liquid0_structure(bee_spec):
    from_inh = bee_spec.inhibitory[bee_spec.pre]
    assert int(from_inh.sum()) == 263
    assert int((~from_inh).sum()) == 925
    assert bee_spec.inhibitory.sum() == 120
    # a regression guard (the checksum this code gave when the float32 rounding of the draws went in), not
    # a check against the author: the synapse counts above and tests/test_ch5.py (the author's readouts
    # drawing on these liquids) are those
    assert bee_spec.checksum() == "f03db525a8e345bf11861a4690b9bb4be78eefa691ef1a2413fcaf237c446921"
    # weights are folded Gaussians around A with the sign of the presynaptic type
    assert np.all(bee_spec.weight[from_inh] < 0) and np.all(bee_spec.weight[~from_inh] > 0)
    autapses = np.mean(bee_spec.pre == bee_spec.post)
    assert 0.10 < autapses < 0.16


def test_bee_liquid_depends_on_threads_and_seeds():
    a = bee_liquid([1, 2, 3, 4, 5])
    b = bee_liquid([1, 2, 3, 4, 5], threads=1)
    assert a.checksum() != b.checksum()
    with pytest.raises(ValueError, match="seeds must be 5"):
        bee_liquid([1, 2, 3])
    with pytest.raises(ValueError, match="threads=7"):
        bee_liquid([1, 2, 3, 4, 5], threads=7)


def test_bee_constants_ranges(bee_spec):
    i_off, v_res = bee_constants([1604, 4865, 5606, 394, 3298])
    assert np.array_equal(i_off, bee_spec.i_offset)
    assert 13.5 <= i_off.min() and i_off.max() <= 14.5
    assert 13.8 <= v_res.min() and v_res.max() <= 14.49


def test_brian_era_liquid_structure(brian_era_spec):
    s = brian_era_spec
    from_inh = s.inhibitory[s.pre]
    assert int((~from_inh).sum()) == 1015 and int(from_inh.sum()) == 304
    # a regression guard (this code's checksum, the per-neuron constants included), not the author's liquid
    assert s.checksum() == "c8d26deba15a7b6df645fd3f8ddede2ec65be99fefaa13d3b9aa05a17bc80a5a"
    assert s.semantics == "exact" and s.stp and s.v_reset_per_spike
    ee = (~from_inh) & ~s.inhibitory[s.post]
    assert np.allclose(s.delay[ee], 1.5) and np.allclose(s.delay[~ee], 0.8)
    assert np.all(s.delay_steps() == 0)  # Brian 1.4 truncation at 2 ms
    assert np.all(s.U >= 0) and np.all(s.D >= 0) and np.all(s.F >= 0)


def test_brian_era_liquid_is_its_readable_loop_bit_for_bit(brian_era_spec):
    """The fast builder against the readable loop of the author's construction (one RandomState, per ordered
    pair U, D, F, W then the acceptance draw)."""
    from lsmarm.liquid import brian_era_liquid_loop

    slow = brian_era_liquid_loop(93200)
    for name in ("positions", "inhibitory", "pre", "post", "weight", "delay", "U", "D", "F"):
        assert np.array_equal(getattr(slow, name), getattr(brian_era_spec, name)), name
    assert slow.checksum() == brian_era_spec.checksum() and slow.meta == brian_era_spec.meta


def test_spec_roundtrip(tmp_path, bee_spec):
    p = bee_spec.save(tmp_path / "liq.npz")
    back = LiquidSpec.load(p)
    assert back.checksum() == bee_spec.checksum()
    assert back.params == bee_spec.params and back.semantics == "bee"
    assert np.array_equal(back.v_reset, bee_spec.v_reset)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=r"bad\.npz: not a LiquidSpec file"):
        LiquidSpec.load(tmp_path / "bad.npz")


def test_spec_validation(bee_spec):
    with pytest.raises(ValueError, match="post must be shaped"):
        bee_spec.replace(post=bee_spec.post[:-1])
    with pytest.raises(ValueError, match="neuron indices"):
        bee_spec.replace(pre=bee_spec.pre + 600)


def test_maass_liquid_statistics():
    s = maass_liquid(rng=3)
    assert s.n == 600 and s.inhibitory.sum() == 120
    assert 900 < s.n_synapses < 1500
    s2 = maass_liquid(rng=3)
    assert s.checksum() == s2.checksum()


def test_trial_constants(bee_spec):
    c1 = trial_constants(bee_spec, np.random.default_rng(1))
    c2 = trial_constants(bee_spec, np.random.default_rng(1))
    assert np.array_equal(c1.v_init, c2.v_init)
    assert np.array_equal(c1.i_offset, bee_spec.i_offset)
    assert 13.5 <= c1.v_init.min() and c1.v_init.max() <= 14.9


def test_damage(bee_spec, rng):
    alive = drop_synapses(bee_spec, 0.5, rng)
    from_inh = bee_spec.inhibitory[bee_spec.pre]
    assert (~alive[from_inh]).sum() == round(0.5 * from_inh.sum())
    assert (~alive[~from_inh]).sum() == round(0.5 * (~from_inh).sum())
    n_alive = kill_neurons(bee_spec, 60, rng)
    assert (~n_alive).sum() == 60
    d = damage_one_column([bee_spec] * 5, 30, rng)
    assert sum(x.neuron_alive is not None for x in d) == 1
    cols = kill_columns(5, 2, rng)
    assert cols.sum() == 3
    with pytest.raises(ValueError, match="d=5"):
        kill_columns(5, 5, rng)
    with pytest.raises(ValueError, match="fraction=1.5"):
        drop_synapses(bee_spec, 1.5, rng)
    with pytest.raises(ValueError, match="neuron_alive must be shaped"):
        Damage(neuron_alive=np.ones(3, bool)).validate(bee_spec)


def test_spec_arrays_are_private_and_read_only(bee_spec):
    w = bee_spec.weight.copy()
    spec = bee_spec.replace(weight=w)
    assert spec.weight is not w and w.flags.writeable  # the caller's array is copied, not frozen
    with pytest.raises(ValueError):
        spec.weight[0] = 1.0
    w[0] += 1.0  # changing the caller's array does not change the spec
    assert spec.weight[0] == bee_spec.weight[0]
    import pickle

    back = pickle.loads(pickle.dumps(spec))  # as worker processes get it
    assert not back.weight.flags.writeable and np.array_equal(back.weight, spec.weight)


def _author_pickle(path):
    """One of the author's chapter-3 pickles (a dict of lists of tuples of numpy scalars), read with an
    unpickler that builds nothing but numpy scalars and dtypes."""
    import pickle

    class Few(pickle.Unpickler):
        def find_class(self, module, name):
            if module in ("numpy.core.multiarray", "numpy._core.multiarray") and name == "scalar":
                from numpy._core.multiarray import scalar

                return scalar
            if module == "numpy" and name == "dtype":
                return np.dtype
            raise pickle.UnpicklingError(f"{path}: global {module}.{name} refused")

    with open(path, "rb") as f:
        return Few(f, encoding="latin1").load()


def test_brian_era_liquid_is_the_authors_stored_liquid(brian_era_spec, author_data):
    """The chapter-3 liquid re-created from structure seed 93200 against the author's stored liquid
    (IJCNN2017 inhibitory_index_L_RDC2.pickle and output_L_L_RDC2.pickle): the 120 inhibitory indices
    and all 1319 synapses with their W (nA), U, D, F (ms) and delay (ms)."""
    s = brian_era_spec
    folder = author_data / "IJCNN2017"
    inh = _author_pickle(folder / "inhibitory_index_L_RDC2.pickle")
    assert sorted(int(i) for i in inh) == np.flatnonzero(s.inhibitory).tolist()
    stored = _author_pickle(folder / "output_L_L_RDC2.pickle")
    rows = [(int(pre), int(post), float(w), float(u), float(d), float(f), float(delay))
            for group in ("exc", "inh") for (pre, post), _, (w, u, d, f), delay, _ in stored[group]]
    assert len(stored["exc"]) == 1015 and len(stored["inh"]) == 304
    ours = sorted(zip(s.pre.tolist(), s.post.tolist(), s.weight.tolist(), s.U.tolist(), s.D.tolist(), s.F.tolist(),
                      s.delay.tolist()))
    theirs = sorted(rows)
    assert [r[:2] for r in ours] == [r[:2] for r in theirs]
    np.testing.assert_allclose(np.array([r[2:] for r in ours]), np.array([r[2:] for r in theirs]), rtol=1e-12, atol=0)
