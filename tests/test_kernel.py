"""The native kernel against the numpy reference steppers (lsmarm.backends.reference): spike for
spike and bit for bit, per-step vs whole-trial, thread counts, instruction sets, damage, closed-loop
modes and error messages."""

import numpy as np
import pytest

from lsmarm import _kernel
from lsmarm.backends import get
from lsmarm.backends.native import NativeBackend, draw_noise, draw_resets
from lsmarm.backends.protocol import ClosedLoopTask, TrialSetup
from lsmarm.encoding import arm2dof_code, baxter_code, baxter_index_noise
from lsmarm.liquid import Damage, kill_neurons, drop_synapses, trial_constants
from lsmarm.readout import filter_states

from lsmarm.backends.reference import closed_loop_reference, step_trial


@pytest.fixture(scope="module")
def code():
    return baxter_code()


@pytest.fixture(scope="module")
def code3():
    return arm2dof_code((-11.93, -2.30), (9.93, 3.35))


def teacher_inputs(code, T, seed=0):
    """(T, 4) indices of a smooth joint trajectory on the Baxter code, with the training index noise."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, T)[:, None]
    ph = rng.uniform(0, 2 * np.pi, 4)
    values = 0.9 * np.sin(t * np.array([1.0, 2.0, 1.5, 0.5]) + ph)
    return baxter_index_noise(code.indices(values), code, rng)


def arm_inputs(code, T, seed=0):
    """(T, 6) random-walk indices on the chapter-3 code (every group active)."""
    rng = np.random.default_rng(seed)
    local = np.clip(np.cumsum(rng.integers(-2, 3, (T, 6)), axis=0) + 25, 0, 49)
    return local + np.arange(6) * 50


def constants_and_noise(spec, seed, T, sigma=None):
    c = trial_constants(spec, np.random.default_rng(seed))
    s = spec.params.i_noise if sigma is None else sigma
    return c, draw_noise(seed, T, spec.n, s)


# --------------------------------------------------------------------------------------------------
# semantics vs the reference steppers


def test_bee_matches_reference_1000_steps(bee_spec, code):
    T = 1000
    act = teacher_inputs(code, T)
    c, noise = constants_and_noise(bee_spec, 11, T)
    ref_spk, ref_v = step_trial(bee_spec, code, act, c, noise)
    b = NativeBackend(bee_spec, code)
    b.reset(TrialSetup(seed=11, constants=c, noise=noise))
    r = b.run(act, record_v=True)
    assert ref_spk.mean() > 0.05  # a live liquid (~100 Hz at dt = 2 ms)
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)
    np.testing.assert_array_equal(r.filtered, filter_states(ref_spk, bee_spec.params.dt))
    # the internal generator is the same noise as the drawn array
    b.reset(TrialSetup(seed=11))
    np.testing.assert_array_equal(b.run(act).spikes, ref_spk)


@pytest.mark.parametrize("dt, tref", [(0.1, (0.4, 0.2)), (0.5, (3.0, 1.0)), (2.0, (0.0, 5.9))])
def test_bee_refractory_holds_as_the_timer(bee_spec, code, dt, tref):
    """The bee loops count a neuron's hold in steps (Model::hold_e) where the ``"bee"`` step of
    lsmarm.params decrements a double timer; the counts are the timer's own: 0.4 - 0.1 - 0.1 - 0.1 - 0.1
    is 2.8e-17 > 0 in doubles, so a 0.4 ms refractory period at dt = 0.1 ms holds for 5 steps, not 4.
    Every ISA, against the numpy reference's timer, with and without dead neurons."""
    import dataclasses

    p = dataclasses.replace(bee_spec.params, dt=dt, tau_refrac_E=tref[0], tau_refrac_I=tref[1])
    spec = dataclasses.replace(bee_spec, params=p)
    T = 300
    act = teacher_inputs(code, T)
    c, noise = constants_and_noise(spec, 5, T)
    dead = Damage(neuron_alive=np.arange(spec.n) % 7 != 3)
    for damage in (None, dead):
        ref_spk, ref_v = step_trial(spec, code, act, c, noise, damage=damage)
        assert ref_spk.mean() > 0.01
        try:
            for isa in ("auto", "avx2", "sse2"):
                _kernel.lsm_set_isa(isa)
                b = NativeBackend(spec, code)
                b.reset(TrialSetup(seed=5, constants=c, noise=noise, damage=damage))
                r = b.run(act, record_v=True)
                np.testing.assert_array_equal(r.spikes, ref_spk)
                np.testing.assert_array_equal(r.v, ref_v)
        finally:
            _kernel.lsm_set_isa("auto")


def test_bee_refractory_hold_out_of_range(bee_spec, code):
    import dataclasses

    p = dataclasses.replace(bee_spec.params, dt=1e-3, tau_refrac_E=70.0)
    with pytest.raises(ValueError, match="65535"):
        NativeBackend(dataclasses.replace(bee_spec, params=p), code)


@pytest.mark.parametrize("rule", ["truncate", "round"])
def test_exact_stp_matches_reference_1000_steps(brian_era_spec, code3, rule):
    spec = brian_era_spec.replace(delay_rule=rule)
    assert spec.stp and spec.v_reset_per_spike
    if rule == "round":
        assert spec.delay_steps().max() == 1  # EE 1.5 ms -> one step
    T = 1000
    act = arm_inputs(code3, T)
    c, noise = constants_and_noise(spec, 5, T)
    resets = draw_resets(5, T, spec.n, spec.params.v_reset)
    ref_spk, ref_v = step_trial(spec, code3, act, c, noise, reset_draws=resets)
    b = NativeBackend(spec, code3)
    b.reset(TrialSetup(seed=5, constants=c, noise=noise, reset_draws=resets))
    r = b.run(act, record_v=True)
    assert ref_spk.mean() > 0.01
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)
    # internal noise and reset draws = the drawn arrays
    b.reset(TrialSetup(seed=5, constants=c))
    r2 = b.run(act, record_v=True)
    np.testing.assert_array_equal(r2.spikes, ref_spk)
    np.testing.assert_array_equal(r2.v, ref_v)


def test_exact_stp_with_damage_matches_reference(brian_era_spec, code3):
    """STP delivery takes each synapse's weight from the trial's delivery records: cut synapses deliver 0 and
    dead neurons stay silent, as the numpy reference computes them (v bit for bit)."""
    spec = brian_era_spec
    T = 300
    act = arm_inputs(code3, T)
    rng = np.random.default_rng(8)
    dmg = Damage(synapse_alive=drop_synapses(spec, 0.3, rng), neuron_alive=kill_neurons(spec, 40, rng))
    c, noise = constants_and_noise(spec, 6, T)
    resets = draw_resets(6, T, spec.n, spec.params.v_reset)
    ref_spk, ref_v = step_trial(spec, code3, act, c, noise, damage=dmg, reset_draws=resets)
    b = NativeBackend(spec, code3)
    b.reset(TrialSetup(seed=6, constants=c, noise=noise, reset_draws=resets, damage=dmg))
    r = b.run(act, record_v=True)
    assert ref_spk.mean() > 0.01
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)


def test_exact_without_stp_and_fixed_reset(bee_spec, code):
    spec = bee_spec.replace(semantics="exact", delay=np.full(bee_spec.n_synapses, 2.0))  # 1 step delays
    T = 300
    act = teacher_inputs(code, T, 3)
    c, noise = constants_and_noise(spec, 2, T)
    ref_spk, ref_v = step_trial(spec, code, act, c, noise)
    b = NativeBackend(spec, code)
    b.reset(TrialSetup(seed=2, constants=c, noise=noise))
    r = b.run(act, record_v=True)
    assert ref_spk.any()
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)


def test_spinnaker_matches_reference(bee_spec, code):
    spec = bee_spec.replace(delay=np.where(bee_spec.inhibitory[bee_spec.pre], 2.0, 4.0))  # 1 and 2 ticks
    T = 400
    act = teacher_inputs(code, T, 4)
    c, noise = constants_and_noise(spec, 8, T)
    ref_spk, ref_v = step_trial(spec, code, act, c, noise, semantics="spinnaker")
    b = NativeBackend(spec, code, semantics="spinnaker")
    b.reset(TrialSetup(seed=8, constants=c, noise=noise))
    r = b.run(act, record_v=True)
    assert ref_spk.mean() > 0.01
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)


def test_bee_liquid_without_code_and_zero_noise(bee_spec):
    b = NativeBackend(bee_spec)
    c = trial_constants(bee_spec, np.random.default_rng(0))
    b.reset(TrialSetup(seed=0, noise_sigma=0.0, constants=c))
    r = b.run(np.zeros((50, 0), dtype=np.int64), record_v=True)
    ref_spk, ref_v = step_trial(bee_spec, None, np.zeros((50, 0), dtype=np.int64), c, np.zeros((1, bee_spec.n)))
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)


# --------------------------------------------------------------------------------------------------
# APIs agree with each other


@pytest.mark.parametrize("which", ["bee", "exact"])
def test_per_step_equals_whole_trial(which, bee_spec, brian_era_spec, code, code3):
    spec, cd = (bee_spec, code) if which == "bee" else (brian_era_spec, code3)
    T = 200
    act = teacher_inputs(cd, T) if which == "bee" else arm_inputs(cd, T)
    b = NativeBackend(spec, cd)
    b.reset(TrialSetup(seed=3))
    whole = b.run(act)
    b.reset(TrialSetup(seed=3))
    steps = np.array([b.step(a) for a in act])
    np.testing.assert_array_equal(steps, whole.spikes)
    np.testing.assert_array_equal(b.read_filter(), whole.filtered[-1])
    # a trial split in two runs continues where it stopped
    b.reset(TrialSetup(seed=3))
    first, second = b.run(act[:77]), b.run(act[77:])
    np.testing.assert_array_equal(np.vstack([first.spikes, second.spikes]), whole.spikes)
    np.testing.assert_array_equal(np.vstack([first.filtered, second.filtered]), whole.filtered)


def test_protocol_lookup():
    assert get("native") is NativeBackend


def test_batch_open_loop_threads_identical(bee_spec, code):
    T, B = 300, 6
    acts = np.stack([teacher_inputs(code, T, s) for s in range(B)])
    setups = [TrialSetup(seed=100 + s) for s in range(B)]
    res = {th: NativeBackend.batch_open_loop(bee_spec, code, setups, acts, threads=th, record_spikes=True)
           for th in (1, 2, 4)}
    for th in (2, 4):
        for a, b in zip(res[1], res[th]):
            np.testing.assert_array_equal(a.spikes, b.spikes)
            np.testing.assert_array_equal(a.filtered, b.filtered)
    # equal to single trials, and the out= buffer path
    single = NativeBackend(bee_spec, code)
    single.reset(setups[2])
    np.testing.assert_array_equal(single.run(acts[2]).filtered, res[1][2].filtered)
    out = np.empty((B, T, bee_spec.n))
    r = NativeBackend.batch_open_loop(bee_spec, code, setups, acts, threads=2, out=out)
    np.testing.assert_array_equal(out[4], res[1][4].filtered)
    assert r[4].filtered is not None
    # rows that are not 64-byte aligned (one double off): the unaligned stores, the same states
    odd = np.empty(B * T * bee_spec.n + 1)[1:].reshape(B, T, bee_spec.n)
    NativeBackend.batch_open_loop(bee_spec, code, setups, acts, threads=1, out=odd)
    np.testing.assert_array_equal(odd, out)
    # the states returned are 64-byte aligned (the streaming stores' rows)
    assert res[1][0].filtered.ctypes.data % 64 == 0 and res[1][0].filtered.flags.c_contiguous
    assert not np.array_equal(res[1][0].spikes, res[1][1].spikes)  # different seeds, different trials


def _require_isa(isa: str) -> None:
    """Skip, saying so, when this CPU cannot run the ``isa`` paths the test is about."""
    best = _kernel.lsm_set_isa("auto")
    order = ("sse2", "avx2", "avx512")
    if order.index(best) < order.index(isa):
        pytest.skip(f"this CPU has no {isa.upper()} (best: {best}): the {isa} kernel paths cannot run here, so "
                    "this test cannot exercise them")


@pytest.mark.parametrize("isa", ["avx2", "avx512"])
def test_instruction_sets_identical(bee_spec, brian_era_spec, code, code3, isa):
    """The ``isa`` paths give the SSE2 paths' bits: open loop in every semantics (exact with the one-step hold
    and with Brian 1.4's rule), and a closed loop."""
    from lsmarm.liquid import brian_era_liquid

    _require_isa(isa)
    isas = ("sse2", isa)
    b14_spec = brian_era_liquid(refractory="brian1.4")
    out = {}
    try:
        for isa in isas:
            _kernel.lsm_set_isa(isa)
            for name, spec, cd, act in (("bee", bee_spec, code, teacher_inputs(code, 200)),
                                        ("exact", brian_era_spec, code3, arm_inputs(code3, 200)),
                                        ("b14", b14_spec, code3, arm_inputs(code3, 200)),
                                        ("spinnaker", bee_spec, code, teacher_inputs(code, 200))):
                b = NativeBackend(spec, cd, semantics=name if name == "spinnaker" else None)
                b.reset(TrialSetup(seed=1))
                out[isa, name] = b.run(act, record_v=True)
            task = closed_task([bee_spec] * 2, code, "monolithic", 100)
            out[isa, "closed"] = NativeBackend.closed_loop([bee_spec] * 2, task, [TrialSetup(seed=s) for s in (1, 2)],
                                                           record_outputs=True)
    finally:
        _kernel.lsm_set_isa("auto")
    for isa in isas[1:]:
        for name in ("bee", "exact", "b14", "spinnaker"):
            np.testing.assert_array_equal(out["sse2", name].spikes, out[isa, name].spikes)
            np.testing.assert_array_equal(out["sse2", name].v, out[isa, name].v)
            np.testing.assert_array_equal(out["sse2", name].filtered, out[isa, name].filtered)
        np.testing.assert_array_equal(out["sse2", "closed"].command, out[isa, "closed"].command)
        np.testing.assert_array_equal(out["sse2", "closed"].outputs, out[isa, "closed"].outputs)
    np.testing.assert_array_equal(draw_noise(3, 50, 613, 1.5), _noise_scalar(3, 50, 613, 1.5))


@pytest.mark.parametrize("isa", ["avx2", "avx512"])
def test_refractory_periods_not_by_type(bee_spec, code, monkeypatch, isa):
    """The AVX-512 bee loop takes tref by neuron type (every LiquidSpec's); a model whose tref is not
    (a direct kernel caller's) runs the generic loop and its passes. Here one excitatory neuron's tref
    is 3 ms + 1e-9, which holds it for as many steps: the same trial either way, on the ``isa`` paths."""
    import dataclasses

    _require_isa(isa)

    from lsmarm.backends import native

    act = teacher_inputs(code, 300)
    typed = NativeBackend(bee_spec, code)
    typed.reset(TrialSetup(seed=4))
    want = typed.run(act, record_v=True)
    e = int(np.flatnonzero(~bee_spec.inhibitory)[3])
    real = native.refractory

    def odd(spec, semantics=None):
        tr = real(spec, semantics)
        tr[e] += 1e-9
        return tr

    monkeypatch.setattr(native, "refractory", odd)
    spec = dataclasses.replace(bee_spec)  # a new spec object: a model of its own
    try:
        for level in (isa, "sse2"):
            _kernel.lsm_set_isa(level)
            b = NativeBackend(spec, code)
            assert not b._model.tref_by_type and typed._model.tref_by_type
            b.reset(TrialSetup(seed=4))
            got = b.run(act, record_v=True)
            np.testing.assert_array_equal(got.spikes, want.spikes)
            np.testing.assert_array_equal(got.v, want.v)
            np.testing.assert_array_equal(got.filtered, want.filtered)
    finally:
        _kernel.lsm_set_isa("auto")
    assert want.spikes[:, e].sum() > 10


def test_instruction_set_switched_within_a_trial(bee_spec, code):
    """Each step's spike-reading passes use what that step's loop left (bits or list)."""
    best = _kernel.lsm_set_isa("auto")
    if best == "sse2":
        pytest.skip("no AVX2 on this CPU")
    act = teacher_inputs(code, 60)
    b = NativeBackend(bee_spec, code)
    b.reset(TrialSetup(seed=5))
    whole = b.run(act)
    b.reset(TrialSetup(seed=5))
    spikes, filt = [], []
    try:
        for t in range(60):
            _kernel.lsm_set_isa("sse2" if t % 2 else best)
            spikes.append(b.step(act[t]))
            _kernel.lsm_set_isa(best if t % 2 else "sse2")
            filt.append(b.read_filter())
        _kernel.lsm_set_isa(best)
        b.reset(TrialSetup(seed=5))
        part = b.run(act[:30])
        _kernel.lsm_set_isa("sse2")
        rest = b.run(act[30:])
    finally:
        _kernel.lsm_set_isa("auto")
    np.testing.assert_array_equal(np.array(spikes), whole.spikes)
    np.testing.assert_array_equal(np.array(filt), whole.filtered)
    np.testing.assert_array_equal(np.concatenate([part.spikes, rest.spikes]), whole.spikes)
    np.testing.assert_array_equal(np.concatenate([part.filtered, rest.filtered]), whole.filtered)


def _noise_scalar(seed, steps, n, sigma):
    """draw_noise on the scalar (SSE2) path, for comparing the vectorised generators with it."""
    try:
        _kernel.lsm_set_isa("sse2")
        return draw_noise(seed, steps, n, sigma)
    finally:
        _kernel.lsm_set_isa("auto")


def test_closed_loop_encoder_is_numpy_argmin():
    rng = np.random.default_rng(3)
    grids = [np.linspace(-1, 1, 150), np.linspace(0.3, 0.9, 7), np.sort(rng.uniform(-2, 2, 40)),
             np.array([0.0, 0.0, 1.0, 1.0, 1.0, 2.0]), np.array([5.0]), rng.uniform(-1, 1, 9)]  # last: unsorted
    for g in grids:
        mids = (g[:-1] + g[1:]) / 2  # ties between neighbours
        v = np.concatenate([g, mids, np.nextafter(mids, np.inf), np.nextafter(mids, -np.inf),
                            rng.uniform(g.min() - 1, g.max() + 1, 2000), [-1e300, 1e300, np.inf, -np.inf]])
        want = np.array([np.argmin(np.abs(g - np.nan_to_num(x))) for x in v])
        np.testing.assert_array_equal(_kernel.lsm_encode_index(g, v), want)
    assert _kernel.lsm_encode_index(grids[0], np.array([np.nan]))[0] == -1


def test_noise_draws_are_gaussian_and_seeded():
    z = draw_noise(7, 400, 500, 2.0)
    assert z.shape == (400, 500)
    assert abs(z.mean()) < 0.02 and abs(z.std() - 2.0) < 0.02
    # the distribution, tails and wedges included: 1.2 M draws (a ziggurat without its slow path, or
    # with a wrong tail, fails these by far)
    from scipy import stats
    big = draw_noise(11, 2000, 600, 1.0).ravel()
    assert stats.kstest(big, "norm").pvalue > 1e-3
    edges = np.linspace(-4.5, 4.5, 361)
    h, _ = np.histogram(big, edges)
    p = np.diff(stats.norm.cdf(edges)) * big.size
    assert stats.chi2.sf(((h - p) ** 2 / p).sum(), len(h) - 1) > 1e-3
    for t in (3.0, 3.6541528853610088, 4.0):  # the ziggurat's tail starts at R = 3.654
        expect = 2 * stats.norm.sf(t) * big.size
        assert abs((np.abs(big) > t).sum() - expect) < 5 * np.sqrt(expect)
    pairs = draw_noise(3, 2000, 600, 1.0)  # the two halves of one random word are independent
    assert abs(np.corrcoef(pairs[:, 0::2].ravel(), pairs[:, 1::2].ravel())[0, 1]) < 5e-3
    assert abs(np.corrcoef(np.abs(pairs[:, 0::2]).ravel(), np.abs(pairs[:, 1::2]).ravel())[0, 1]) < 5e-3
    for n in (1, 2, 15, 16, 17, 33, 1025, 2001):  # every row length: vector body, scalar rest, slow list
        np.testing.assert_array_equal(draw_noise(5, 7, n, 1.3), _noise_scalar(5, 7, n, 1.3))
    # rows are drawn in blocks; a block starting anywhere gives the same rows
    whole = draw_noise(5, 9, 600, 1.3)
    np.testing.assert_array_equal(_kernel.lsm_draw_noise(5, 5, 600, 1.3, 3), whole[3:8])
    np.testing.assert_array_equal(z, draw_noise(7, 400, 500, 2.0))
    assert not np.array_equal(z, draw_noise(8, 400, 500, 2.0))
    u = draw_resets(7, 100, 500, (13.8, 14.5))
    assert u.min() >= 13.8 and u.max() < 14.5 and abs(u.mean() - 14.15) < 0.01


def test_trial_constants_drawn_by_the_kernel_are_numpys(bee_spec, brian_era_spec):
    """The kernel's copy of numpy's SeedSequence + PCG64 + uniform gives numpy's bits (seeds of one,
    two and three... 32-bit words, 0 and 2**64 - 1 included), and the native backend's constants are
    trial_constants(spec, default_rng(seed)) whether the spec fixes i_offset and v_reset or not."""
    import dataclasses

    from lsmarm.backends.native import _drawn_constants

    lo, hi = np.array([13.5, -2.0, 0.0, 5.0]), np.array([14.9, 3.0, 1e-3, 5.0])
    for seed in [*range(200), 2**32 - 1, 2**32, 2**32 + 1, 2**63 + 12345, 2**64 - 1]:
        g = np.random.default_rng(seed)
        ref = np.stack([g.uniform(a, b, 61) for a, b in zip(lo, hi)])
        np.testing.assert_array_equal(_kernel.lsm_numpy_uniforms(seed, lo, hi, 61), ref)
    assert _kernel.lsm_numpy_uniforms(3, lo, hi, 0).shape == (4, 0)
    with pytest.raises(ValueError, match="finite"):
        _kernel.lsm_numpy_uniforms(3, np.array([0.0]), np.array([np.inf]), 5)
    with pytest.raises(ValueError, match="lo <= hi"):  # as numpy's uniform refuses high < low
        _kernel.lsm_numpy_uniforms(3, np.array([1.0]), np.array([0.5]), 5)
    free = dataclasses.replace(bee_spec, i_offset=None, v_reset=None)
    half = dataclasses.replace(bee_spec, v_reset=None)
    for spec in (bee_spec, brian_era_spec, free, half):
        for seed in (0, 1, 977, 2**64 - 1):
            want = trial_constants(spec, np.random.default_rng(seed))
            got = _drawn_constants(spec, seed)
            for k in ("v_init", "i_offset", "v_reset"):
                np.testing.assert_array_equal(getattr(got, k), getattr(want, k))
    # and a trial started from the drawn constants is the trial started from numpy's
    b = NativeBackend(free, None)
    b.reset(TrialSetup(seed=41))
    r1 = b.run(np.full((50, b._model.G), -1, dtype=np.int64))
    b.reset(TrialSetup(seed=41, constants=trial_constants(free, np.random.default_rng(41))))
    r2 = b.run(np.full((50, b._model.G), -1, dtype=np.int64))
    np.testing.assert_array_equal(r1.filtered, r2.filtered)
    assert r1.spikes.any()


# --------------------------------------------------------------------------------------------------
# damage (thesis sections 7.2.2-7.2.5)


def test_damage_neurons_and_synapses(bee_spec, code):
    T = 300
    act = teacher_inputs(code, T, 9)
    rng = np.random.default_rng(4)
    alive = kill_neurons(bee_spec, 60, rng)
    syn = drop_synapses(bee_spec, 0.25, rng)
    dmg = Damage(synapse_alive=syn, neuron_alive=alive)
    c, noise = constants_and_noise(bee_spec, 21, T)
    b = NativeBackend(bee_spec, code)
    b.reset(TrialSetup(seed=21, constants=c, noise=noise, damage=dmg))
    r = b.run(act, record_v=True)
    dead = ~alive
    assert not r.spikes[:, dead].any()
    assert np.all(r.filtered[:, dead] == 0.0)
    np.testing.assert_array_equal(r.v[:, dead], np.broadcast_to(c.v_init[dead], (T, dead.sum())))
    ref_spk, ref_v = step_trial(bee_spec, code, act, c, noise, damage=dmg)
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)
    # synapse damage = the same liquid with those weights set to 0
    b0 = NativeBackend(bee_spec.replace(weight=np.where(syn, bee_spec.weight, 0.0)), code)
    b0.reset(TrialSetup(seed=21, constants=c, noise=noise, damage=Damage(neuron_alive=alive)))
    np.testing.assert_array_equal(b0.run(act).spikes, r.spikes)
    # and the damage goes away with the next reset
    b.reset(TrialSetup(seed=21, constants=c, noise=noise))
    assert b.run(act).spikes[:, dead].any()


@pytest.mark.parametrize("float32_weights", [True, False])
def test_delivery_record_widths(bee_spec, code, float32_weights):
    """Weights that are float32 values (Bee's) go through 8-byte delivery records, others through
    16-byte ones: both match the reference, intact and with synapses cut."""
    from lsmarm.backends.native import _model

    spec = bee_spec if float32_weights else bee_spec.replace(weight=bee_spec.weight * (1 + 2.0 ** -40))
    assert _model(spec, code, "bee", "truncate", 30.0).float32_weights is float32_weights
    T = 300
    act = teacher_inputs(code, T, 5)
    c, noise = constants_and_noise(spec, 8, T)
    syn = drop_synapses(spec, 0.3, np.random.default_rng(8))
    b = NativeBackend(spec, code)
    for dmg in (None, Damage(synapse_alive=syn)):
        b.reset(TrialSetup(seed=8, constants=c, noise=noise, damage=dmg))
        ref_spk, _ = step_trial(spec, code, act, c, noise, damage=dmg)
        np.testing.assert_array_equal(b.run(act).spikes, ref_spk)


@pytest.mark.parametrize("center_scale", [1.0, 0.37])
def test_input_weight_pool(bee_spec, code, center_scale):
    """The contiguous input rows are stored as windows of one pool: the Baxter code's 600 rows of 150
    weights are one 299-value profile; a code whose rows do not shift by whole neurons shares
    (almost) nothing. Either way the trial matches the reference stepper."""
    import dataclasses

    from lsmarm.backends.native import _model

    cd = dataclasses.replace(code, center_scale=center_scale)
    pool = _model(bee_spec, cd, "bee", "truncate", 30.0).input_pool_size
    if center_scale == 1.0:
        assert pool == 2 * 150 - 1
    else:
        assert pool > 100 * 150
    T = 200
    act = teacher_inputs(cd, T, 4)
    c, noise = constants_and_noise(bee_spec, 6, T)
    b = NativeBackend(bee_spec, cd)
    b.reset(TrialSetup(seed=6, constants=c, noise=noise))
    ref_spk, ref_v = step_trial(bee_spec, cd, act, c, noise)
    r = b.run(act, record_v=True)
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)


def test_model_cache_follows_the_spec(bee_spec, code):
    """The native model cache reuses a model while the spec holds the same read-only arrays, and
    rebuilds it when an array is swapped, or made writeable and changed."""
    from lsmarm.backends.native import _model

    spec = bee_spec.replace()
    m = _model(spec, code, "bee", "truncate", 30.0)
    assert _model(spec, code, "bee", "truncate", 30.0) is m
    spec.weight = np.where(np.arange(spec.n_synapses) == 0, 0.0, spec.weight)  # swapped (writeable) array
    m2 = _model(spec, code, "bee", "truncate", 30.0)
    assert m2 is not m and m2.float32_weights
    w = spec.weight.copy()
    w.flags.writeable = False
    spec.weight = w  # a new object with the same values: the fingerprint keeps the model
    assert _model(spec, code, "bee", "truncate", 30.0) is m2
    w.flags.writeable = True
    w[1] = 0.5 + 2.0 ** -40  # changed in place: rebuilt (and no longer float32 weights)
    m3 = _model(spec, code, "bee", "truncate", 30.0)
    assert m3 is not m2 and not m3.float32_weights


def test_damage_exact(brian_era_spec, code3):
    T = 200
    act = arm_inputs(code3, T, 2)
    alive = kill_neurons(brian_era_spec, 60, np.random.default_rng(1))
    c, noise = constants_and_noise(brian_era_spec, 3, T)
    resets = draw_resets(3, T, brian_era_spec.n, brian_era_spec.params.v_reset)
    dmg = Damage(neuron_alive=alive)
    b = NativeBackend(brian_era_spec, code3)
    b.reset(TrialSetup(seed=3, constants=c, noise=noise, damage=dmg, reset_draws=resets))
    r = b.run(act, record_v=True)
    assert not r.spikes[:, ~alive].any() and np.all(r.filtered[:, ~alive] == 0)
    ref_spk, ref_v = step_trial(brian_era_spec, code3, act, c, noise, damage=dmg, reset_draws=resets)
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)


# --------------------------------------------------------------------------------------------------
# closed loop


def closed_task(specs, code, mode, steps, seed=0, column_alive=None):
    rng = np.random.default_rng(seed)
    J = code.n_groups
    n = [s.n for s in specs]
    if mode == "monolithic":
        readouts = [(rng.normal(0, 0.02, (J, sum(n))), rng.normal(0, 0.1, J))]
    else:
        readouts = [(rng.normal(0, 0.02, (J, k)), rng.normal(0, 0.1, J)) for k in n]
    return ClosedLoopTask(code=code, readouts=readouts, bias=np.array([0.1, -0.2, 0.3, 0.0]),
                          range_=np.array([0.8, 1.1, 0.9, 1.2]), start=np.array([0.05, -0.1, 0.2, 0.3]),
                          steps=steps, mode=mode, column_alive=column_alive)


@pytest.mark.parametrize("mode,L,alive", [("single", 1, None), ("parallel", 3, None), ("serial", 3, None),
                                          ("modular", 3, [True, False, True]),
                                          ("monolithic", 3, [True, True, False])])
def test_closed_loop_modes_match_reference(bee_spec, code, mode, L, alive):
    specs = [bee_spec] * L
    steps = 150
    task = closed_task(specs, code, mode, steps, column_alive=None if alive is None else np.array(alive))
    setups = [TrialSetup(seed=40 + i) for i in range(L)]
    res = NativeBackend.closed_loop(specs, task, setups, record_outputs=True, record_spikes=True)
    consts = [trial_constants(s, np.random.default_rng(st.seed)) for s, st in zip(specs, setups)]
    noises = [draw_noise(st.seed, steps, s.n, s.params.i_noise) for s, st in zip(specs, setups)]
    cmd, outs, rasters = closed_loop_reference(specs, task, consts, noises)
    for a, b in zip(res.spikes, rasters):
        np.testing.assert_array_equal(a, b)
    # the readout dot product sums in another order than numpy's: equal to rounding
    np.testing.assert_allclose(res.command, cmd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.outputs, outs, rtol=0, atol=1e-12)
    assert res.command.shape == (steps + 1, 4) and np.all(res.command[0] == task.start)
    assert np.ptp(res.command[1:], axis=0).max() > 1e-3  # the loop moves


def test_batch_closed_loop_threads_identical(bee_spec, code):
    specs = [bee_spec] * 2
    task = closed_task(specs, code, "parallel", 120)
    trials = [[TrialSetup(seed=10 * b + i) for i in range(2)] for b in range(5)]
    r1 = NativeBackend.batch_closed_loop(specs, task, trials, threads=1, record_spikes=True)
    for th in (2, 4):
        rt = NativeBackend.batch_closed_loop(specs, task, trials, threads=th, record_spikes=True)
        for a, b in zip(r1, rt):
            np.testing.assert_array_equal(a.command, b.command)
            for x, y in zip(a.spikes, b.spikes):
                np.testing.assert_array_equal(x, y)
    one = NativeBackend.closed_loop(specs, task, trials[3])
    np.testing.assert_array_equal(one.command, r1[3].command)


def _batch_commands(spec, code, threads):
    task = closed_task([spec], code, "single", 60)
    res = NativeBackend.batch_closed_loop([spec], task, [[TrialSetup(seed=s)] for s in range(6)], threads=threads)
    return np.stack([r.command for r in res])


def test_batch_pool_survives_fork_and_concurrent_calls(bee_spec, code):
    """The batch's worker threads persist between calls: a forked child (multiprocessing's default
    on Linux) makes its own, and calls from two Python threads at once both finish with the same
    results as one thread."""
    import multiprocessing
    import threading

    want = _batch_commands(bee_spec, code, 1)
    np.testing.assert_array_equal(_batch_commands(bee_spec, code, 2), want)  # the pool now exists
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as p:
        got = p.apply_async(_batch_commands, (bee_spec, code, 2)).get(timeout=120)
    np.testing.assert_array_equal(got, want)
    out = [None, None]

    def call(i):
        out[i] = _batch_commands(bee_spec, code, 2)

    ts = [threading.Thread(target=call, args=(i,)) for i in range(2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(timeout=120)
    for o in out:
        np.testing.assert_array_equal(o, want)


# --------------------------------------------------------------------------------------------------
# errors


def test_errors(bee_spec, code):
    b = NativeBackend(bee_spec, code)
    with pytest.raises(ValueError, match="reset"):
        b.step(np.zeros(4, dtype=np.int64))
    b.reset(TrialSetup(seed=1))
    with pytest.raises(ValueError, match="integer"):
        b.step(np.zeros(4))
    with pytest.raises(ValueError, match=r"shaped \(4,\)"):
        b.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match="out of range"):
        b.step(np.array([0, 1, 2, 600]))
    with pytest.raises(ValueError, match="out of range"):
        b.run(np.full((5, 4), -2))
    with pytest.raises(ValueError, match=r"shaped \(steps, 4\)"):
        b.run(np.zeros((5, 3), dtype=np.int64))
    bad = np.zeros((10, bee_spec.n))
    bad[3, 7] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        b.reset(TrialSetup(seed=1, noise=bad))
    with pytest.raises(ValueError, match="noise must be shaped"):
        b.reset(TrialSetup(seed=1, noise=np.zeros((10, 5))))
    with pytest.raises(ValueError, match="seed"):
        b.reset(TrialSetup(seed=-1))
    with pytest.raises(ValueError, match="noise_sigma"):
        b.reset(TrialSetup(seed=1, noise_sigma=float("nan")))
    with pytest.raises(ValueError, match="neuron_alive"):
        b.reset(TrialSetup(seed=1, damage=Damage(neuron_alive=np.ones(5, dtype=bool))))
    with pytest.raises(ValueError, match="bool"):
        b.reset(TrialSetup(seed=1, damage=Damage(neuron_alive=np.ones(bee_spec.n))))
    with pytest.raises(ValueError, match="unknown option"):
        NativeBackend(bee_spec, code, colour="red")
    with pytest.raises(ValueError, match="stp"):
        NativeBackend(bee_spec.replace(stp=True), code)
    with pytest.raises(ValueError, match="semantics"):
        NativeBackend(bee_spec, code, semantics="nest")
    task = closed_task([bee_spec], code, "single", 10)
    with pytest.raises(ValueError, match="exactly one liquid"):
        NativeBackend.closed_loop([bee_spec] * 2, closed_task([bee_spec] * 2, code, "single", 10),
                                  [TrialSetup(seed=0)] * 2)
    wrong = ClosedLoopTask(code=code, readouts=[(np.zeros((4, 599)), np.zeros(4))], bias=task.bias,
                           range_=task.range_, start=task.start, steps=10, mode="single")
    with pytest.raises(ValueError, match="readouts"):
        NativeBackend.closed_loop([bee_spec], wrong, [TrialSetup(seed=0)])
    nan_start = ClosedLoopTask(code=code, readouts=task.readouts, bias=task.bias, range_=task.range_,
                               start=np.array([0.0, np.nan, 0.0, 0.0]), steps=10, mode="single")
    with pytest.raises(ValueError, match="NaN"):
        NativeBackend.closed_loop([bee_spec], nan_start, [TrialSetup(seed=0)])
    with pytest.raises(ValueError, match="threads"):
        NativeBackend.batch_closed_loop([bee_spec], task, [[TrialSetup(seed=0)]], threads=0)


@pytest.mark.parametrize("semantics", ["bee", "exact", "spinnaker"])
def test_odd_sized_liquid(semantics):
    """27 neurons (not a multiple of the vector width): padding lanes change nothing."""
    from lsmarm.liquid import maass_liquid

    spec = maass_liquid((3, 3, 3), rng=2, semantics=semantics if semantics != "spinnaker" else "bee",
                        stp=semantics == "exact")
    T = 300
    c, noise = constants_and_noise(spec, 1, T, sigma=3.0)
    resets = draw_resets(1, T, spec.n, spec.params.v_reset)
    act = np.zeros((T, 0), dtype=np.int64)
    ref_spk, ref_v = step_trial(spec, None, act, c, noise, semantics=semantics, reset_draws=resets)
    b = NativeBackend(spec, None, semantics=semantics)
    b.reset(TrialSetup(seed=1, constants=c, noise=noise, reset_draws=resets))
    r = b.run(act, record_v=True)
    assert ref_spk.any()
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)
    np.testing.assert_array_equal(r.filtered, filter_states(ref_spk, spec.params.dt))


def test_filter_time_constant_far_below_the_step(bee_spec, code):
    """filter_tau << dt: the decay rounds to 0 and the states are the spikes themselves."""
    act = teacher_inputs(code, 50)
    b = NativeBackend(bee_spec, code, filter_tau=1e-3)
    b.reset(TrialSetup(seed=3))
    r = b.run(act)
    assert r.spikes.any()
    np.testing.assert_array_equal(r.filtered, r.spikes.astype(float))
    np.testing.assert_array_equal(r.filtered, filter_states(r.spikes, bee_spec.params.dt, tau=1e-3))


def test_step_constants_against_hand_values_at_2ms():
    """The kernel's per-step constants at dt = 2 ms for Bee's neuron (tau_m 30 ms, cm 30 nF, tau_syn_E 3,
    tau_syn_I 6 ms), computed by hand, and the reference's independent transcription equal to them."""
    import math

    from lsmarm.backends.native import step_constants
    from lsmarm.backends.reference import semantics_constants
    from lsmarm.equivalence import square_spec

    spec = square_spec()
    bee = step_constants(spec, "bee")
    assert bee[:4].tolist() == pytest.approx([1 - 2 / 3, 1 - 2 / 6, 2 / 30, 2 / 30], rel=1e-15)
    e3, e6, e30 = math.exp(-2 / 3), math.exp(-2 / 6), math.exp(-2 / 30)
    exact = step_constants(spec, "exact")
    assert exact.tolist() == pytest.approx([e30, 30 * 3 * (e3 - e30) / (30 * (3 - 30)), 30 * 6 * (e6 - e30) / (30 * (6 - 30)),
                                            (1 - e30), e3, e6], rel=1e-14)
    spin = step_constants(spec, "spinnaker")
    assert spin.tolist() == pytest.approx([e30, 1.0, 1.5 * (1 - e3), 3.0 * (1 - e6), e3, e6], rel=1e-14)
    for sem in ("bee", "exact", "spinnaker"):
        assert np.array_equal(step_constants(spec, sem), semantics_constants(spec, sem))


def test_exact_propagators_solve_the_linear_system():
    """The exact semantics' propagators are the matrix exponential of the LIF + exponential-current system
    over one step (with tau_m != cm and unequal synaptic time constants)."""
    from scipy.linalg import expm

    from lsmarm.backends.native import step_constants
    from lsmarm.equivalence import square_spec

    spec = square_spec()
    spec = spec.replace(params=spec.params.replace(tau_m=20.0, cm=0.5, tau_syn_E=5.0, tau_syn_I=10.0, dt=0.1))
    tm, cm, te, ti, dt = 20.0, 0.5, 5.0, 10.0, 0.1
    # state (v - v_rest, ie, ii, I) with dI/dt = 0
    A = np.array([[-1 / tm, 1 / cm, 1 / cm, 1 / cm], [0, -1 / te, 0, 0], [0, 0, -1 / ti, 0], [0, 0, 0, 0]])
    P = expm(A * dt)
    pmm, pme, pmi, pmc, pee, pii = step_constants(spec, "exact")
    np.testing.assert_allclose([pmm, pme, pmi, pmc, pee, pii], [P[0, 0], P[0, 1], P[0, 2], P[0, 3], P[1, 1], P[2, 2]],
                               rtol=1e-12)


VARIED = dict(tau_m=20.0, cm=0.5, tau_syn_E=4.0, tau_syn_I=9.0, v_rest=-1.0, dt=1.0)
"""Parameters where no two time constants coincide and nothing is zero: a swapped tau_m and cm, a
tau_syn_I taken for twice tau_syn_E, a dropped v_rest or a hard-coded 2 ms step changes the trial."""


@pytest.mark.parametrize("semantics", ["bee", "exact", "spinnaker"])
def test_varied_parameters_match_reference(bee_spec, code, semantics):
    """Every semantics against the numpy reference (whose constants are written independently) with
    tau_m != cm, tau_syn_I != 2 tau_syn_E, v_rest != 0 and dt = 1 ms."""
    import dataclasses

    p = dataclasses.replace(bee_spec.params, **VARIED)
    # weights scaled for cm = 0.5 nF (the liquid stays alive rather than saturating)
    spec = bee_spec.replace(params=p, semantics=semantics, weight=bee_spec.weight * (0.5 / 30.0))
    T = 400
    act = teacher_inputs(code, T)
    c, noise = constants_and_noise(spec, 5, T)
    noise = noise * (0.5 / 30.0)
    ref_spk, ref_v = step_trial(spec, code, act, c, noise, semantics=semantics)
    b = NativeBackend(spec, code, semantics=semantics)
    b.reset(TrialSetup(seed=5, constants=c, noise=noise))
    r = b.run(act, record_v=True)
    assert 0.005 < ref_spk.mean() < 0.5  # alive, not saturated
    np.testing.assert_array_equal(r.spikes, ref_spk)
    np.testing.assert_array_equal(r.v, ref_v)
