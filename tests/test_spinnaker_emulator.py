"""SpiNNaker emulator: hand-computed ticks, numpy reference vs C++ core bit for bit, the backend."""

import numpy as np
import pytest

from lsmarm.backends import ClosedLoopTask, TrialSetup, get
from lsmarm.encoding import baxter_code, normalisation, normalise
from lsmarm.liquid import Damage, LiquidSpec, TrialConstants, bee_liquid
from lsmarm.params import BEE_PARAMS
from lsmarm.readout import RidgeAccumulator, baxter_training_rows
from spinnaker import description as D
from spinnaker.emulator import NativeCore, NumpyCore, SpinnakerBackend, noise_currents
from spinnaker.export import describe

SQUARE = [[8504, 6373, 6528, 9820, 4728], [6878, 1704, 9127, 4863, 8948]]


def _tiny(weight=50.0, delay_ms=4.0, n=2, params=BEE_PARAMS):
    """n neurons, one synapse 0 -> 1."""
    return LiquidSpec(positions=np.zeros((n, 3)), inhibitory=np.zeros(n, bool), pre=[0], post=[1], weight=[weight],
                      delay=[delay_ms], U=[0.0], D=[0.0], F=[0.0], params=params,
                      i_offset=np.zeros(n), v_reset=np.full(n, 13.0))


def _consts(v_init, i_off, v_res):
    return TrialConstants(np.asarray(v_init, float), np.asarray(i_off, float), np.asarray(v_res, float))


@pytest.mark.parametrize("core_cls", [NumpyCore, NativeCore])
def test_hand_computed_ticks(core_cls):
    """Neuron 0 starts above threshold and spikes in tick 0; its weight lands 2 ticks later (delay 4 ms)."""
    spec = _tiny()
    c = _consts([20.0, 5.0], [0.0, 1.5], [13.0, 13.0])
    d = describe([spec], constants=[c])
    core = core_cls(d, "liquid0")
    net_exp = int(d.arrays["liquid0.exp_tc"][0])
    R = int(d.arrays["liquid0.r_membrane"][0])
    dec, ini = int(d.arrays["liquid0.decay_E"][0]), int(d.arrays["liquid0.init_E"][0])
    shift = d.population("liquid0")["synapses"]["shifts"][0]
    field = int(np.rint(50.0 * 2 ** (15 - shift)))
    thr = int(D.to_s1615(15.0))
    v = [int(D.to_s1615(20.0)), int(D.to_s1615(5.0))]
    ioff = [0, int(D.to_s1615(1.5))]
    isyn1 = 0
    timer0 = 0
    T_ref = int(d.arrays["liquid0.t_refract"][0])
    assert T_ref == 2  # ceil(3 ms / 2 ms)
    zero = np.zeros(2, np.int32)
    for t in range(5):
        if t == 2:  # ring buffer transfer at the start of tick 2
            isyn1 += D.decay_s1615(field << shift, ini)
        spk = core.tick(np.zeros(0, np.int64), zero)
        # neuron 0
        if timer0 <= 0:
            alpha = D.mul_k(ioff[0], R) + 0
            v[0] = alpha - D.mul_k(net_exp, alpha - v[0])
        else:
            timer0 -= 1
        s0 = v[0] >= thr
        if s0:
            v[0], timer0 = int(D.to_s1615(13.0)), T_ref
        # neuron 1
        alpha = D.mul_k(isyn1 + ioff[1], R)
        v[1] = alpha - D.mul_k(net_exp, alpha - v[1])
        isyn1 = D.decay_s1615(isyn1, dec)
        assert list(spk.astype(bool)) == [s0, v[1] >= thr]
        st = core.state()
        assert int(st["v"][0]) == v[0] and int(st["v"][1]) == v[1], t
        assert int(st["isyn_exc"][1]) == isyn1, t
    assert spk is not None and core.counters()["spikes"].sum() == 1


def _readouts(specs, code, theta, bias, span):
    out = []
    for s in specs:
        b = SpinnakerBackend(s, code)
        acc = RidgeAccumulator(1.0)
        for k in range(2):
            b.reset(TrialSetup(seed=100 + k))
            r = b.run(code.indices(normalise(theta, bias, span)))
            acc.partial_fit(*baxter_training_rows(r.filtered, theta, bias, span))
        ro, _ = acc.readout()
        out.append((ro.coef_, ro.intercept_))
    return out


@pytest.fixture(scope="module")
def square_pair():
    specs = [bee_liquid(s) for s in SQUARE]
    code = baxter_code()
    t = np.arange(1000) * 0.002
    theta = np.stack([0.3 * np.sin(2 * np.pi * t / 2 + p) for p in range(4)], 1)
    bias, span = normalisation(theta)
    return specs, code, theta, bias, span, _readouts(specs, code, theta, bias, span)


def test_numpy_and_native_agree_bit_for_bit_closed_loop(square_pair):
    """A 2000-tick parallel closed-loop trial of two liquids: commands, spikes and counters identical."""
    specs, code, theta, bias, span, ros = square_pair
    task = ClosedLoopTask(code=code, readouts=ros, bias=bias, range_=span, start=theta[0], steps=2000, mode="parallel")
    setups = [TrialSetup(seed=11), TrialSetup(seed=12)]
    a = SpinnakerBackend.closed_loop(specs, task, setups, record_spikes=True, core="native")
    b = SpinnakerBackend.closed_loop(specs, task, setups, record_spikes=True, core="numpy")
    assert np.array_equal(a.command, b.command)
    for sa, sb in zip(a.spikes, b.spikes):
        assert np.array_equal(sa, sb)
    for ca, cb in zip(a.extras["counters"], b.extras["counters"]):
        for k in ca:
            assert np.array_equal(ca[k], cb[k])
    rate = np.mean([s.mean() for s in a.spikes]) / 0.002
    assert 20 < rate < 200  # Hz; the liquid is alive
    assert np.abs(np.diff(a.command, axis=0)).max() > 0  # the arm moves
    assert a.extras["counters"][0]["spikes"].sum() == a.spikes[0].sum()


@pytest.mark.parametrize("mode,options", [
    ("parallel", {"host_latency": 3, "packet_loss": 0.2}),
    ("serial", {"packet_loss": 0.05}),
    ("monolithic", {"host_latency": 1}),
    ("parallel", {"noise": "chip"}),
])
def test_kernel_loop_is_the_host_loop(square_pair, mode, options, monkeypatch):
    """The whole-trial kernel loop (``_kernel.spin_closed_loop``) and the tick-by-tick host loop give the same
    commands, outputs, spikes, inputs sent, losses and counters, in every mode, with latency and packet loss
    and with a dead column."""
    from spinnaker import emulator as E

    specs, code, theta, bias, span, ros = square_pair
    if mode == "monolithic":
        ros = [(np.concatenate([c for c, _ in ros], axis=1) / 2, np.mean([i for _, i in ros], axis=0))]
    alive = [True, False] if mode == "monolithic" else None
    task = ClosedLoopTask(code=code, readouts=ros, bias=bias, range_=span, start=theta[0], steps=400, mode=mode,
                          column_alive=alive)
    setups = [TrialSetup(seed=21), TrialSetup(seed=22)]
    got = {}
    for name in ("kernel", "host"):
        if name == "host":
            monkeypatch.setattr(E, "_kernel_loop", E._host_loop)
        got[name] = SpinnakerBackend.closed_loop(specs, task, setups, record_spikes=True, record_outputs=True,
                                                 record_inputs=True, **options)
    a, b = got["kernel"], got["host"]
    assert np.array_equal(a.command, b.command) and np.array_equal(a.outputs, b.outputs)
    assert np.array_equal(a.extras["inputs"], b.extras["inputs"]) and np.array_equal(a.extras["lost"], b.extras["lost"])
    for sa, sb in zip(a.spikes, b.spikes):
        assert np.array_equal(sa, sb)
    for ca, cb in zip(a.extras["counters"], b.extras["counters"]):
        for k in ca:
            assert np.array_equal(ca[k], cb[k])
    assert np.abs(np.diff(a.command, axis=0)).max() > 0
    if options.get("packet_loss"):
        assert a.extras["lost"].min() > 0


def test_saturation_and_wraps_agree(square_pair):
    """A too-small expected summed weight saturates ring buffers, a tiny C_m wraps the membrane maths."""
    specs, code = square_pair[0], square_pair[1]
    spec = specs[0].replace(params=specs[0].params.replace(cm=0.05))
    d = describe([spec], code, max_expected_summed_weight=(20.0, 10.0))
    assert d.report["projections"]["liquid0_exc"]["n_masked"] > 0
    rng = np.random.default_rng(0)
    act = code.indices(np.clip(np.cumsum(rng.normal(0, 0.05, (300, 4)), 0), -1, 1))
    cur = noise_currents(rng, 300, spec.n, 0, int(D.to_s1615(1.0)))
    res = []
    for cls in (NumpyCore, NativeCore):
        core = cls(d, "liquid0")
        spk, v = core.run(act, cur, record_v=True)
        res.append((spk, v, core.counters(), core.state()))
    assert np.array_equal(res[0][0], res[1][0]) and np.array_equal(res[0][1], res[1][1])
    for k in res[0][2]:
        assert np.array_equal(res[0][2][k], res[1][2][k])
    assert res[0][2]["saturations"].sum() > 0 and res[0][2]["wraps"].sum() > 0
    for k in ("v", "isyn_exc", "isyn_inh", "timer", "ring"):
        assert np.array_equal(res[0][3][k], res[1][3][k]), k


@pytest.mark.parametrize("isa", ["auto", "sse2"])
@pytest.mark.parametrize("n", [29, 64])
def test_native_core_vectors_and_tail_agree(n, isa):
    """The C++ core's neuron update and ring-buffer transfer run 8 neurons per AVX2 vector and the rest (n % 8)
    one by one (every neuron one by one without AVX2, isa="sse2"): with n = 29 both parts, with n = 64 vectors
    only, against the numpy core tick by tick -- spikes, v, the synaptic currents, timers and the wrap,
    saturation and spike counters, with a tiny C_m (the membrane maths wraps), refractory holds, strong and
    negative currents and dead neurons."""
    from lsmarm import _kernel

    _kernel.lsm_set_isa(isa)
    try:
        _core_agrees_with_numpy(n)
    finally:
        _kernel.lsm_set_isa("auto")


def _core_agrees_with_numpy(n):
    rng = np.random.default_rng(n)
    S = 6 * n
    inh, pre = rng.random(n) < 0.25, rng.integers(0, n, S)
    spec = LiquidSpec(positions=np.zeros((n, 3)), inhibitory=inh, pre=pre, post=rng.integers(0, n, S),
                      weight=rng.uniform(5.0, 80.0, S) * np.where(inh[pre], -1.0, 1.0),
                      delay=rng.choice([2.0, 4.0, 6.0], S), U=np.zeros(S), D=np.zeros(S), F=np.zeros(S),
                      params=BEE_PARAMS.replace(cm=0.05), i_offset=rng.uniform(13.0, 15.5, n),
                      v_reset=np.full(n, 13.5))
    c = _consts(rng.uniform(10.0, 16.0, n), rng.uniform(13.0, 15.5, n), np.full(n, 13.5))
    d = describe([spec], constants=[c], max_expected_summed_weight=(40.0, 20.0))
    T = 200
    cur = noise_currents(rng, T, n, 0, int(D.to_s1615(4.0)))
    cur[50] = np.iinfo(np.int32).max  # extreme currents: the input sum wraps
    cur[51] = np.iinfo(np.int32).min
    alive = rng.random(n) > 0.2
    out = []
    for cls in (NumpyCore, NativeCore):
        core = cls(d, "liquid0")
        core.reset(core.net.v_init, core.net.i_offset, core.net.v_reset, alive)
        rows = []
        for k in range(T):
            spk = core.tick(np.zeros(0, np.int64), cur[k])
            st = core.state()
            rows.append((spk.copy(), *(np.asarray(st[key]).copy() for key in ("v", "isyn_exc", "isyn_inh", "timer"))))
        out.append((rows, core.counters()))
    for k, (a, b) in enumerate(zip(out[0][0], out[1][0])):
        for x, y in zip(a, b):
            assert np.array_equal(np.asarray(x, np.int64), np.asarray(y, np.int64)), k
    for key in out[0][1]:
        assert np.array_equal(out[0][1][key], out[1][1][key]), key
    counters = out[0][1]
    assert counters["wraps"].sum() > 0 and counters["spikes"].sum() > 0
    spikes = np.array([r[0] for r in out[0][0]])
    assert not spikes[:, ~alive].any() and spikes[:, alive].any()
    assert (np.array([r[4] for r in out[0][0]]) > 0).any()  # some neurons held


def test_ring_buffer_saturates_at_0xffff():
    """Two spikes of weight field 40000 onto one target in one tick: 0xFFFF and one saturation."""
    spec = LiquidSpec(positions=np.zeros((3, 3)), inhibitory=np.zeros(3, bool), pre=[0, 1], post=[2, 2],
                      weight=[40000 / 2 ** 14, 40000 / 2 ** 14], delay=[2.0, 2.0], U=[0, 0], D=[0, 0], F=[0, 0],
                      i_offset=np.zeros(3), v_reset=np.zeros(3))
    d = describe([spec], constants=[_consts([20, 20, 0], [0, 0, 0], [0, 0, 0])], max_expected_summed_weight=(1.0, 1.0))
    assert d.population("liquid0")["synapses"]["shifts"] == [1, 1]
    for cls in (NumpyCore, NativeCore):
        core = cls(d, "liquid0")
        core.tick(np.zeros(0, np.int64), np.zeros(3, np.int32))
        st = core.state()
        assert int(st["ring"][0, 1 & (st["ring"].shape[1] - 1), 2]) == 0xFFFF
        assert core.counters()["saturations"].sum() == 1


def test_backend_step_equals_run_and_is_deterministic(square_pair):
    specs, code = square_pair[0], square_pair[1]
    act = code.indices(np.zeros((50, 4)))
    b = get("spinnaker")(specs[0], code, threads=1)
    b.reset(TrialSetup(seed=3))
    r = b.run(act, record_v=True)
    b.reset(TrialSetup(seed=3))
    stepped = np.stack([b.step(a) for a in act])
    assert np.array_equal(stepped, r.spikes)
    assert r.v.shape == (50, 600) and r.v.max() < 15.0  # after a tick V is below threshold (or reset)
    b.reset(TrialSetup(seed=4))
    assert not np.array_equal(b.run(act).spikes, r.spikes)
    # supplied zero noise equals sigma 0
    b.reset(TrialSetup(seed=3, noise=np.zeros((1, 600))))
    z1 = b.run(act).spikes
    b.reset(TrialSetup(seed=3, noise_sigma=0.0))
    assert np.array_equal(b.run(act).spikes, z1)


def test_backend_damage(square_pair):
    specs, code = square_pair[0], square_pair[1]
    act = code.indices(np.zeros((40, 4)))
    b = SpinnakerBackend(specs[0], code)
    dead = np.zeros(600, bool)
    dead[:300] = True
    b.reset(TrialSetup(seed=1, damage=Damage(neuron_alive=~dead)))
    r = b.run(act)
    assert not r.spikes[:, :300].any() and r.spikes[:, 300:].any()
    b.reset(TrialSetup(seed=1, damage=Damage(synapse_alive=np.zeros(specs[0].n_synapses, bool))))
    r0 = b.run(act)
    b.reset(TrialSetup(seed=1))
    r1 = b.run(act)
    assert not np.array_equal(r0.spikes, r1.spikes)


def test_backend_refuses_bad_input(square_pair):
    specs, code = square_pair[0], square_pair[1]
    with pytest.raises(ValueError, match="unknown option"):
        SpinnakerBackend(specs[0], code, colour=3)
    b = SpinnakerBackend(specs[0], code)
    with pytest.raises(ValueError, match="reset"):
        b.step(np.zeros(4, np.int64))
    b.reset(TrialSetup(seed=0))
    with pytest.raises(ValueError, match="active"):
        b.step(np.array([0, 1, 2, 600 * 2]))
    with pytest.raises(ValueError, match="core"):
        SpinnakerBackend(specs[0], code, core="gpu")


def test_kernel_loop_and_noise_refuse_bad_arguments(square_pair):
    """The emulator's kernel entry points name what is wrong (a direct caller gets an exception, not a crash)."""
    from lsmarm import _kernel
    from spinnaker import emulator as E

    specs, code, theta, bias, span, ros = square_pair
    task = ClosedLoopTask(code=code, readouts=ros, bias=bias, range_=span, start=theta[0], steps=20, mode="parallel")
    liqs = E._ensemble(specs, code, {})
    for lq, s in zip(liqs, (5, 6)):
        lq.reset(TrialSetup(seed=s))
    cores = [lq.core._c for lq in liqs]
    grid = np.array([np.asarray(g, float) for g in code.grids])
    coefs = [np.ascontiguousarray(c) for c, _ in ros]
    icpts = np.array([i for _, i in ros])
    cur = [np.zeros((20, s.n), np.int32) for s in specs]
    args = dict(cores=cores, mode=1, grid=grid, coefs=coefs, intercepts=icpts, bias=bias, range=span, start=theta[0],
                steps=20, column_alive=np.ones(2, bool), currents=cur, fdecay=0.9)
    _kernel.spin_closed_loop(**args)  # the arguments as given are fine
    for change, match in ((dict(currents=cur[:1]), "one \\(steps, n\\) array per liquid"),
                          (dict(currents=[c[:5] for c in cur]), "currents\\[0\\] must be shaped \\(20, "),
                          (dict(latency=21), "latency=21 is out of range"), (dict(fdecay=1.5), "fdecay=1.5"),
                          (dict(in_drop=np.zeros((20, 2, 3), np.uint8)), "in_drop must be shaped \\(20, 2, 4\\)"),
                          (dict(cores=[cores[0], "x"]), "cores\\[1\\] must be a SpinCore"),
                          (dict(column_alive=np.zeros(2, bool)), "kills every liquid"),
                          (dict(steps=0), "steps=0 is out of range")):
        with pytest.raises(ValueError, match=match):
            _kernel.spin_closed_loop(**{**args, **change})
    with pytest.raises(RuntimeError, match="in use by a call"):  # one core twice in one loop
        _kernel.spin_closed_loop(**{**args, "cores": [cores[0], cores[0]]})
    with pytest.raises(ValueError, match="seeds must be shaped \\(S, 4\\)"):
        _kernel.spin_kiss(np.zeros((2, 3), np.uint64), 5)
    with pytest.raises(ValueError, match="32-bit words"):
        _kernel.spin_kiss(np.full((1, 4), 1 << 40, np.uint64), 5)
    ki, wi, fi = E.zig_tables()
    with pytest.raises(ValueError, match="256 values"):
        _kernel.spin_noise(0, 1, 0, 1, ki[:5], wi, fi, 2, 3, 0, 1)
    with pytest.raises(ValueError, match="int32 values"):
        _kernel.spin_noise(0, 1, 0, 1, ki, wi, fi, 2, 3, 0, 1 << 33)
