"""The C++ kernel against hostile callers (issue #15 items 4, 6 and 7): the raw ``lsmarm._kernel`` entry
points with mismatched sizes, None, huge and overflowing values raise a Python exception naming the value
(never abort, segfault or read past a buffer); a trial whose state or command becomes non-finite stops
with NonFiniteError naming the trial and the first step; one simulator object used by two threads at once
refuses the second use with RuntimeError, while separate objects still run in parallel."""

import threading

import numpy as np
import pytest

from lsmarm import _kernel as K
from lsmarm.backends.native import NativeBackend
from lsmarm.backends.protocol import ClosedLoopTask, NonFiniteError, Plant, TrialSetup
from lsmarm.backends.hostloop import run_stepwise
from lsmarm.encoding import baxter_code
from lsmarm.liquid import maass_liquid

BEE = np.array([1 - 2 / 3, 1 - 2 / 6, 2 / 30, 2 / 30, 0.0, 0.0])


def model(n, semantics=0, constants=BEE, S=0, dsteps=0, G=0, **kw):
    """A raw LsmModel of n neurons and S synapses i -> i + 1 (mod n)."""
    pre = np.arange(S, dtype=np.int64) % n
    args = dict(semantics=semantics, constants=constants, dt=2.0, v_rest=0.0, v_thresh=15.0, tref=np.full(n, 3.0),
                inhibitory=np.zeros(n, bool), pre=pre, post=(pre + 1) % n, weight=np.full(S, 5.0),
                delay_steps=np.full(S, dsteps, np.int64), U=np.zeros(S), D=np.zeros(S), F=np.zeros(S), stp=False,
                reset_redraw=False, vr_lo=13.8, vr_hi=14.5, in_start=np.zeros(1, np.int64),
                in_post=np.zeros(0, np.int64), in_weight=np.zeros(0), G=G, filter_decay=0.9)
    args.update(kw)
    return K.LsmModel(**args)


def config(m, n, sigma=1.0, **kw):
    return K.LsmTrialConfig(m, np.full(n, 14.0), np.full(n, 14.0), np.full(n, 13.9), 1, sigma, **kw)


def silent(T):
    return np.zeros((T, 0), np.int64)


# --------------------------------------------------------------------------------------------------
# sizes (item 6)


def test_config_of_another_model_is_refused():
    m64, m600 = model(64), model(600)
    t = K.LsmTrial(m64)
    with pytest.raises(ValueError, match=r"config: the trial config does not fit this model \(64 neurons, 0 synapses\)"
                                         r": v_init, i_offset and v_reset have 600"):
        t.reset(config(m600, 600))
    t = K.LsmTrial(m600)
    with pytest.raises(ValueError, match=r"does not fit this model \(600 neurons.*have 64"):
        t.reset(config(m64, 64))
    with pytest.raises(ValueError, match="reset the trial before running"):
        t.run(silent(3))
    with pytest.raises(ValueError, match="reset the trial before reading its state"):
        t.v
    # a config with damage of another model's synapse count
    a, b = model(8, S=8), model(8, S=5)
    with pytest.raises(ValueError, match="synapse_alive has 5 entries"):
        K.LsmTrial(a).reset(config(b, 8, synapse_alive=np.ones(5, bool)))


def test_batches_refuse_mismatched_models_and_configs():
    m64, m600 = model(64), model(600)
    c64, c600 = config(m64, 64), config(m600, 600)
    with pytest.raises(ValueError, match=r"configs\[1\]: the trial config does not fit this model \(64 neurons"):
        K.lsm_batch_open_loop([m64, m64], [c64, c600], [silent(5), silent(5)], threads=2)
    with pytest.raises(ValueError, match="models, configs and actives must have the same length, got 1, 2 and 2"):
        K.lsm_batch_open_loop([m64], [c64, c64], [silent(5), silent(5)])
    with pytest.raises(ValueError, match=r"models\[0\] must be an LsmModel, got None"):
        K.lsm_batch_open_loop([None], [c64], [silent(5)])
    with pytest.raises(ValueError, match=r"configs\[0\] must be an LsmTrialConfig, got None"):
        K.lsm_batch_open_loop([m64], [None], [silent(5)])
    with pytest.raises(ValueError, match=r"threads=0 is out of range; allowed \[1, 1024\]"):
        K.lsm_batch_open_loop([m64], [c64], [silent(5)], threads=0)
    with pytest.raises(ValueError, match="out must be shaped"):
        K.lsm_batch_open_loop([m64, m600], [c64, c600], [silent(5), silent(5)], out=np.zeros((2, 5, 64)))


def test_none_is_refused_everywhere():
    with pytest.raises(ValueError, match="model must be an LsmModel, got None"):
        K.LsmTrial(None)
    with pytest.raises(ValueError, match="model must be an LsmModel, got None"):
        K.LsmTrialConfig(None, np.zeros(3), np.zeros(3), np.zeros(3), 1, 1.0)
    with pytest.raises(ValueError, match="config must be an LsmTrialConfig, got None"):
        K.LsmTrial(model(8)).reset(None)


def _closed(models, cfgs, steps=5, J=1, M=3, coef=0.0, threads=1):
    L = len(models)
    grid = np.tile(np.linspace(-1, 1, M), (J, 1)) if M else np.zeros((J, 0))
    return K.lsm_closed_loop(models, 1 if L > 1 else 0, grid, [np.full((J, m.n if m else 1), coef) for m in models],
                             np.zeros((L, J)), np.zeros(J), np.ones(J), np.zeros(J), steps, np.ones(L, bool), cfgs,
                             threads)


def _coded(n, J=1, M=3):
    """A model with a J x M code, input u -> neuron u % n."""
    P = J * M
    return model(n, G=J, in_start=np.arange(P + 1, dtype=np.int64), in_post=np.arange(P, dtype=np.int64) % n,
                 in_weight=np.full(P, 1.0))


def test_closed_loop_refuses_bad_sizes():
    m, other = _coded(16), _coded(32)
    c = config(m, 16)
    command, _, _ = _closed([m], [[c]])
    assert command.shape == (1, 6, 1)
    with pytest.raises(ValueError, match=r"configs\[0\]\[0\]: the trial config does not fit this model \(16 neurons"):
        _closed([m], [[config(other, 32)]])
    with pytest.raises(ValueError, match=r"configs\[1\] has 2, the loop 1 liquids"):
        _closed([m], [[c], [c, c]])
    with pytest.raises(ValueError, match=r"configs\[0\]\[0\] must be an LsmTrialConfig, got None"):
        _closed([m], [[None]])
    with pytest.raises(ValueError, match=r"models\[0\] must be an LsmModel, got None"):
        _closed([None], [[c]])
    with pytest.raises(ValueError, match=r"steps=4611686018427387904 is out of range; allowed \[1, 2\*\*40\]"):
        _closed([m], [[c]], steps=2 ** 62)
    with pytest.raises(ValueError, match="at least one point per group"):
        _closed([model(16, G=1)], [[config(model(16, G=1), 16)]], M=0)
    with pytest.raises(ValueError, match=r"threads=100000 is out of range"):
        _closed([m], [[c]], threads=100000)
    with pytest.raises(ValueError, match="coef contains 1e\\+300, out of range"):
        _closed([m], [[c]], coef=1e300)
    with pytest.raises(ValueError, match=r"trials x steps x outputs = .* is out of range"):
        _closed([m], [[c]] * 2 ** 12, steps=2 ** 40)


def test_model_sizes_and_values_are_checked_before_allocating():
    with pytest.raises(ValueError, match=r"neurons x delay slots = 1048576 x 1002 is out of range; allowed at most "
                                         r"268435456"):
        model(2 ** 20, semantics=1, constants=np.array([0.9, 0.1, 0.1, 0.1, 0.9, 0.9]), S=1, dsteps=1000)
    with pytest.raises(ValueError, match=r"delay steps must be in \[0, 100000\]"):
        model(8, semantics=1, constants=np.array([0.9, 0.1, 0.1, 0.1, 0.9, 0.9]), S=1, dsteps=2 ** 40)
    with pytest.raises(ValueError, match=r"constants\[0\]=2 is out of range; allowed \[0, 1\] \(a decay factor"):
        model(8, semantics=1, constants=np.array([2.0, 0.1, 0.1, 0.1, 0.9, 0.9]))
    with pytest.raises(ValueError, match=r"constants contains 1e\+300, out of range; allowed \[-1e\+12, 1e\+12\]"):
        model(8, constants=np.array([0.5, 0.5, 1e300, 0.1, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"weight contains 1e\+308, out of range"):
        model(8, S=2, weight=np.array([1.0, 1e308]))
    with pytest.raises(ValueError, match=r"v_thresh=nan is out of range"):
        model(8, v_thresh=float("nan"))
    with pytest.raises(ValueError, match=r"vr_hi=13 is out of range; allowed \[13.8, "):
        model(8, vr_hi=13.0)
    m = model(8)
    with pytest.raises(ValueError, match=r"noise_sigma=1e\+308 is out of range; allowed \[0, 1e\+12\] nA"):
        config(m, 8, sigma=1e308)
    with pytest.raises(ValueError, match="noise contains 1e\\+300, out of range"):
        config(m, 8, noise=np.full((2, 8), 1e300))


def test_drawing_functions_refuse_overflowing_sizes():
    with pytest.raises(ValueError, match=r"steps x n = 4611686018427387904 x 1024 is out of range; allowed at most "
                                         r"1125899906842624 elements"):
        K.lsm_draw_noise(1, 2 ** 62, 2 ** 10, 1.0)
    with pytest.raises(ValueError, match=r"n=4611686018427387904 is out of range"):
        K.lsm_draw_noise(1, 1, 2 ** 62, 1.0)
    with pytest.raises(ValueError, match="step0 \\+ steps overflows"):
        K.lsm_draw_noise(1, 10, 4, 1.0, 2 ** 63 - 5)
    with pytest.raises(ValueError, match="sigma=1e\\+308 is out of range"):
        K.lsm_draw_noise(1, 10, 4, 1e308)
    with pytest.raises(ValueError, match="steps x n = .* is out of range"):
        K.lsm_draw_resets(1, 2 ** 62, 2 ** 10, 13.8, 14.5)
    with pytest.raises(ValueError, match="lo=nan is out of range"):
        K.lsm_draw_resets(1, 2, 4, float("nan"), 14.5)
    with pytest.raises(ValueError, match="len\\(lo\\) x n = .* is out of range"):
        K.lsm_numpy_uniforms(1, np.zeros(2 ** 12), np.ones(2 ** 12), 2 ** 62)
    with pytest.raises(ValueError, match="n=4611686018427387904 is out of range"):
        K.lsm_floor(2 ** 62, 10, 1)
    with pytest.raises(ValueError, match="threads=5000 is out of range"):
        K.lsm_floor(8, 10, 1, 1.0, 2, 5000)


# --------------------------------------------------------------------------------------------------
# the SpiNNaker core


def _spin_args(n=4, n_inputs=2, slots=16, ibits=8, dbits=4, sources=None):
    i32 = lambda v: np.full(n, v, np.int32)  # noqa: E731
    u32 = lambda v: np.full(n, v, np.uint32)  # noqa: E731
    if sources is None:
        words = np.array([((100 << 16) | (1 << (ibits + 1)) | 1) & 0xFFFFFFFF], np.uint32)  # weight 100, delay 1, target 1
        rows = np.ones(n + 1, np.int64)
        rows[0] = 0
        sources = [(0, n, words, rows, np.array([[0, 0, 0, n, 0, 0]], np.int64))]
    return [n, n, n_inputs, i32(1 << 15), i32(30000), i32(0), i32(15 << 15), i32(2), u32(2 ** 31), u32(2 ** 31),
            u32(2 ** 30), u32(2 ** 30), 0, 0, slots, ibits, dbits, sources]


def test_spin_core_refuses_huge_and_inconsistent_sizes():
    core = K.SpinCore(*_spin_args())
    assert core.tick(np.zeros(0, np.int64), np.zeros(4, np.int32)).shape == (4,)
    a = _spin_args()
    a[14] = 2 ** 62
    with pytest.raises(ValueError, match=r"slots=4611686018427387904 is out of range; allowed a power of two in "
                                         r"\[1, 65536\]"):
        K.SpinCore(*a)
    a = _spin_args(n=2 ** 24, slots=2 ** 16)
    with pytest.raises(ValueError, match=r"ring buffer entries \(2 x slots x n\) = .* is out of range"):
        K.SpinCore(*a)
    with pytest.raises(ValueError, match=r"idx_bits=40, delay_bits=4 are out of range"):
        K.SpinCore(*_spin_args(ibits=40))
    a = _spin_args()
    a[2] = -1
    with pytest.raises(ValueError, match=r"n_inputs=-1 is out of range"):
        K.SpinCore(*a)
    words = np.zeros(1, np.uint32)
    for blocks, what in ((np.array([[0, 0, 0, 4, 0, 2 ** 63 - 2]]), "block 0 out of range"),
                         (np.array([[0, 0, 0, 4, 2 ** 40, 0]]), "block 0 out of range"),
                         (np.array([[0, 0, 3, 1, 0, 0]]), "block 0 out of range")):
        bad = _spin_args(sources=[(0, 4, words, np.array([0, 1, 1, 1, 1]), blocks)])
        with pytest.raises(ValueError, match=what):
            K.SpinCore(*bad)
    with pytest.raises(ValueError, match=r"sources\[0\] must be a \(kind, n_pre, words, rows, blocks\) tuple"):
        K.SpinCore(*_spin_args(sources=[(0, 4)]))
    with pytest.raises(ValueError, match=r"sources\[0\]: kind and n_pre must be integers"):
        K.SpinCore(*_spin_args(sources=[("x", 4, words, np.zeros(5), np.zeros((1, 6)))]))
    # a block reusing one row of many words many times: refused by the total, not allocated
    many = np.zeros(2 ** 16, np.uint32)
    blocks = np.zeros((2 ** 16, 6), np.int64)
    blocks[:, 3] = 1
    with pytest.raises(ValueError, match="decode to more than 67108864 words"):
        K.SpinCore(*_spin_args(sources=[(0, 4, many, np.array([0, 2 ** 16]), blocks)]))


def test_spin_core_input_checked_before_the_tick():
    core = K.SpinCore(*_spin_args())
    with pytest.raises(ValueError, match="input index 7 is out of range; allowed < 2"):
        core.tick(np.array([0, 7]), np.zeros(4, np.int32))
    assert core.state()["t"] == 0  # nothing of the tick happened
    with pytest.raises(ValueError, match="input index 9 is out of range"):
        core.run(np.array([[0], [9]]), np.zeros((2, 4), np.int32), False)
    assert core.state()["t"] == 0


def test_make_core_refuses_huge_delay_slots():
    from spinnaker.emulator import make_core
    from spinnaker.export import describe

    spec = maass_liquid((2, 2, 2), rng=1)
    for field, value, words in (("delay_slots", 2 ** 62, "delay_slots=4611686018427387904 is out of range"),
                                ("idx_bits", 64, "idx_bits=64, delay_bits")):
        d = describe([spec])
        d.population("liquid0")["synapses"][field] = value
        for core in ("native", "numpy"):
            with pytest.raises(ValueError, match=words):
                make_core(d, "liquid0", core)


# --------------------------------------------------------------------------------------------------
# non-finite states and commands (item 4)


@pytest.fixture(scope="module")
def unstable():
    """A bee liquid whose forward-Euler current decay 1 - dt/tau_syn_E = -19 makes ie grow until it overflows."""
    spec = maass_liquid((4, 4, 4), rng=1)
    return spec.replace(params=spec.params.replace(tau_syn_E=0.1))


def _first_bad_step(spec, seed, T):
    """The error a step-by-step trial stops with (the state is checked every 64 steps, the finding traced
    back to its first step by a replay), checked against runs of exactly that many steps and one more."""
    b = NativeBackend(spec, None)
    b.reset(TrialSetup(seed=seed))
    for k in range(T):
        try:
            b.step(np.zeros(0, np.int64))
        except NonFiniteError as err:
            e = err
            assert k - 64 < e.step <= k
            break
    else:
        raise AssertionError("the trial stayed finite")
    b.reset(TrialSetup(seed=seed))
    b.run(silent(e.step))  # steps 0 .. e.step - 1: finite
    assert np.isfinite(b._trial.ie).all() and np.isfinite(b._trial.ii).all() and np.isfinite(b.v).all()
    b.step(np.zeros(0, np.int64))  # step e.step: not finite (not checked yet: 64 steps not done)
    assert not (np.isfinite(b._trial.ie).all() and np.isfinite(b._trial.ii).all() and np.isfinite(b.v).all())
    return e


def test_nonfinite_state_stops_the_trial_at_its_first_step(unstable):
    want = _first_bad_step(unstable, 1, 4000)
    assert want.quantity in ("ie", "ii", "v") and 64 < want.step < 4000
    assert str(want).startswith("setup (seed 1): ") and f"at step {want.step}" in str(want)
    b = NativeBackend(unstable, None)
    b.reset(TrialSetup(seed=1))
    with pytest.raises(NonFiniteError) as e:
        b.run(silent(4000))
    assert (e.value.step, e.value.quantity, e.value.index) == (want.step, want.quantity, want.index)
    assert isinstance(e.value, ValueError) and isinstance(e.value, FloatingPointError)
    with pytest.raises(ValueError, match="reset"):  # the trial was stopped
        b.run(silent(2))
    # a run continuing a trial replays from the state it started from
    b.reset(TrialSetup(seed=1))
    b.run(silent(want.step - 10))
    with pytest.raises(NonFiniteError) as e:
        b.run(silent(100))
    assert e.value.step == want.step
    # a batch names its trial
    specs = [unstable.replace(params=unstable.params.replace(tau_syn_E=3.0)), unstable]
    with pytest.raises(NonFiniteError, match=r"^setups\[1\] \(seed 1\): ") as e:
        NativeBackend.batch_open_loop(specs, None, [TrialSetup(seed=0), TrialSetup(seed=1)], [silent(4000)] * 2,
                                      threads=2)
    assert e.value.step == want.step and e.value.trial == "setups[1] (seed 1)"
    # the raw kernel error carries the fields
    from lsmarm.backends.native import _config

    m = b._model
    cfg = _config(m, unstable, TrialSetup(seed=1), "bee")
    with pytest.raises(K.NonFiniteError, match=r"^trial 1: the .* at step") as e:
        K.lsm_batch_open_loop([m, m], [_config(m, specs[0], TrialSetup(seed=0), "bee"), cfg], [silent(10), silent(4000)])
    assert (e.value.trial, e.value.step, e.value.quantity, e.value.index) == (1, want.step, want.quantity, want.index)


def test_nonfinite_without_history():
    """A trial too long to keep its inputs (history_limit) checks every step instead: the same first step,
    stepped, run, or run in two parts (the second replays from a copy of the state it started from)."""
    m = model(16, constants=np.array([1 - 2 / 0.1, 2 / 3, 1 / 15, 1 / 15, 0, 0]), S=16, G=1)
    cfg = K.LsmTrialConfig(m, np.full(16, 14.0), np.full(16, 20.0), np.full(16, 13.9), 1, 1.0)  # firing
    quiet = lambda T: np.full((T, 1), -1, np.int64)  # noqa: E731
    t = K.LsmTrial(m)
    t.reset(cfg)
    with pytest.raises(K.NonFiniteError) as want:
        t.run(quiet(4000))
    want = want.value
    assert 0 < want.step < 4000
    for limit, how in ((0, "step"), (0, "split"), (10, "split"), (10, "step"), (None, "step")):
        t = K.LsmTrial(m) if limit is None else K.LsmTrial(m, history_limit=limit)
        t.reset(cfg)
        with pytest.raises(K.NonFiniteError) as e:
            if how == "step":
                for _ in range(4000):
                    t.step(np.full(1, -1, np.int64))
            else:
                t.run(quiet(want.step - 10))
                t.run(quiet(100))
        assert (e.value.step, e.value.quantity, e.value.index) == (want.step, want.quantity, want.index), (limit, how)


def test_nonfinite_closed_loop(bee_spec):
    code = baxter_code()
    bad = bee_spec.replace(params=bee_spec.params.replace(tau_syn_I=0.1))
    rng = np.random.default_rng(0)
    task = ClosedLoopTask(code=code, readouts=[(rng.normal(0, 0.02, (4, 600)), np.zeros(4))] * 2,
                          bias=np.zeros(4), range_=np.ones(4), start=np.zeros(4), steps=1500, mode="parallel")
    with pytest.raises(NonFiniteError) as e:
        NativeBackend.batch_closed_loop([bee_spec, bad], task, [[TrialSetup(seed=3), TrialSetup(seed=2)],
                                                                [TrialSetup(seed=1), TrialSetup(seed=1)]], threads=1)
    err = e.value
    assert err.trial == "setups[0] (seed 2, 3)" and err.liquid == 1
    assert str(err).startswith("setups[0] (seed 2, 3), liquid 1: ")
    assert err.quantity in ("v", "ie", "ii") and 0 < err.step < 1500
    # the first step: the same closed loop cut just before it runs through, one step more does not
    for steps, raises in ((err.step, False), (err.step + 1, True)):
        short = ClosedLoopTask(code=code, readouts=task.readouts, bias=task.bias, range_=task.range_, start=task.start,
                               steps=steps, mode="parallel")
        try:
            NativeBackend.closed_loop([bee_spec, bad], short, [TrialSetup(seed=3), TrialSetup(seed=2)])
        except NonFiniteError as again:
            assert raises and again.step == err.step
        else:
            assert not raises


def test_host_loop_checks_every_step(bee_spec):
    class Diverging(Plant):
        def reset(self):
            return np.zeros(4)

        def step(self, k, command):
            return np.full(4, np.inf if k == 3 else 0.0)

    code = baxter_code()
    task = ClosedLoopTask(code=code, readouts=[(np.zeros((4, 600)), np.zeros(4))], bias=np.zeros(4), range_=np.ones(4),
                          start=np.zeros(4), steps=10, mode="single", plant=Diverging())
    with pytest.raises(NonFiniteError, match=r"^setups\[0\] \(seed 5\): the plant's state state\[0\] became inf at "
                                             r"step 3"):
        NativeBackend.batch_closed_loop([bee_spec], task, [[TrialSetup(seed=5)]])
    unstable = bee_spec.replace(params=bee_spec.params.replace(tau_syn_E=0.1))
    task = ClosedLoopTask(code=code, readouts=[(np.zeros((4, 600)), np.zeros(4))], bias=np.zeros(4), range_=np.ones(4),
                          start=np.zeros(4), steps=1500, mode="single", plant=None)
    with pytest.raises(NonFiniteError, match=r"^my trial, liquid 0: the .* at step") as e:
        run_stepwise(NativeBackend, [unstable], task, [TrialSetup(seed=2)], trial_name="my trial")
    assert e.value.liquid == 0


# --------------------------------------------------------------------------------------------------
# threads (item 7)


def _busy_while(target, probe, attempt):
    """Run ``target`` in a thread; once ``probe`` sees it busy (RuntimeError), call ``attempt`` and return
    the RuntimeError it raises (None if it did not) and the target's result."""
    out = {}

    def work():
        out["result"] = target()

    th = threading.Thread(target=work)
    th.start()
    err = None
    while th.is_alive():
        try:
            probe()
        except RuntimeError:
            try:
                attempt()
            except RuntimeError as e:
                err = e
            break
    th.join()
    return err, out.get("result")


def test_one_native_backend_refuses_a_second_thread():
    spec = maass_liquid((4, 4, 4), rng=3)
    T = 400_000
    b = NativeBackend(spec, None)
    ref = NativeBackend(spec, None)
    ref.reset(TrialSetup(seed=4))
    ref.run(silent(T), record_spikes=False, filtered=False)

    def trial():
        b.reset(TrialSetup(seed=4))  # the trial belongs to the thread that resets it
        return b.run(silent(T), record_spikes=False, filtered=False)

    for attempt in (lambda: b.reset(TrialSetup(seed=9)), lambda: b.step(np.zeros(0, np.int64)), lambda: b.v,
                    lambda: b.read_filter(), lambda: b.run(silent(2))):
        err, got = _busy_while(trial, lambda: b.steps_done, attempt)
        assert err is not None and "is in use by a call in another thread" in str(err)
        assert "make one per thread" in str(err)
        np.testing.assert_array_equal(b.v, ref.v)  # the running trial was not disturbed
    # the trial belongs to the thread that reset it
    b.reset(TrialSetup(seed=4))
    box = {}

    def other():
        try:
            b.step(np.zeros(0, np.int64))
        except RuntimeError as e:
            box["err"] = e

    th = threading.Thread(target=other)
    th.start()
    th.join()
    assert "started (reset) by another thread" in str(box["err"])


def test_one_spin_core_refuses_a_second_thread():
    core = K.SpinCore(*_spin_args(n=64))
    T = 300_000
    inputs, cur = np.zeros((T, 1), np.int64), np.zeros((T, 64), np.int32)
    zero = np.zeros(64, np.int32)
    for attempt in (lambda: core.tick(np.zeros(0, np.int64), zero), lambda: core.counters(),
                    lambda: core.run(inputs[:2], cur[:2], False), lambda: core.reset(zero, zero, zero, np.ones(64, np.uint8))):
        def trial():
            core.reset(zero, zero, zero, np.ones(64, np.uint8))
            return core.run(inputs, cur, False)

        err, _ = _busy_while(trial, lambda: core.state(), attempt)
        assert err is not None and "SpinCore" in str(err) and "in use by a call in another thread" in str(err)
        assert core.state()["t"] == T
    core.reset(zero, zero, zero, np.ones(64, np.uint8))  # in this thread (a finished thread's id may be reused)
    box = {}

    def other():
        try:
            core.tick(np.zeros(0, np.int64), zero)
        except RuntimeError as e:
            box["err"] = e

    th = threading.Thread(target=other)
    th.start()
    th.join()
    assert "started (reset) by another thread" in str(box["err"])


def test_separate_objects_run_in_parallel():
    """Two backends of one spec in two threads at once give the serial results (the guards are per object)."""
    spec = maass_liquid((5, 5, 4), rng=2)
    T = 3000
    want = []
    for s in (1, 2):
        b = NativeBackend(spec, None)
        b.reset(TrialSetup(seed=s))
        want.append(b.run(silent(T)).spikes)
    got = [None, None]

    def work(i):
        b = NativeBackend(spec, None)
        for _ in range(3):
            b.reset(TrialSetup(seed=i + 1))
            got[i] = b.run(silent(T)).spikes

    ths = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in ths:
        t.start()
    for t in ths:
        t.join()
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_spinnaker_backend_closed_loops_in_two_threads(bee_spec):
    """The emulator's closed loop caches its cores per thread: two threads running the same ensemble at
    once get the serial commands."""
    from spinnaker.emulator import SpinnakerBackend

    code = baxter_code()
    rng = np.random.default_rng(1)
    task = ClosedLoopTask(code=code, readouts=[(rng.normal(0, 0.02, (4, 600)), np.zeros(4))], bias=np.zeros(4),
                          range_=np.ones(4), start=np.zeros(4), steps=40, mode="single")
    want = [SpinnakerBackend.closed_loop([bee_spec], task, [TrialSetup(seed=s)]).command for s in (1, 2)]
    got = [None, None]

    def work(i):
        got[i] = SpinnakerBackend.closed_loop([bee_spec], task, [TrialSetup(seed=i + 1)]).command

    ths = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in ths:
        t.start()
    for t in ths:
        t.join()
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
