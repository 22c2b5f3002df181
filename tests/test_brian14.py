"""The exact semantics' "brian1.4" refractoriness (lsmarm.params): Brian 1.4.4 as the chapter-3 runs had it
(no voltage hold, its float next-allowed-spike-time test, one reset value per step), spike-identical in the
kernel, the numpy reference and Brian2 with shared noise and reset draws."""

import numpy as np
import pytest

from lsmarm import backends
from lsmarm.backends import TrialSetup
from lsmarm.backends.native import draw_noise, draw_resets
from lsmarm.encoding import arm2dof_code
from lsmarm.liquid import brian_era_liquid, trial_constants
from lsmarm.params import BRIAN_ERA_PARAMS, brian14_times

T = 120


def _spec(stp=True, scale=0.1):
    p = BRIAN_ERA_PARAMS
    p = p.replace(i_noise=p.i_noise * scale, i_offset=(p.i_offset[0] * scale, p.i_offset[1] * scale))
    return brian_era_liquid(93200, p, stp=stp).replace(refractory="brian1.4")


def _inputs(code, seed=1):
    rng = np.random.default_rng(seed)
    vals = np.column_stack([rng.uniform(-1, 1, (T, 2)), rng.uniform(0, 3, (T, 2)), rng.uniform(-10, 10, (T, 1)),
                            rng.uniform(-2, 3, (T, 1))])
    return code.indices(vals)


def _setup(spec, seed=5):
    return TrialSetup(seed=seed, noise=draw_noise(seed, T, spec.n, spec.params.i_noise),
                      reset_draws=draw_resets(seed, T, spec.n, spec.params.v_reset),
                      constants=trial_constants(spec, np.random.default_rng(seed)))


def test_the_float_test_fails_for_26_of_the_first_1000_steps():
    """Brian 1.4's next_allowed = k dt + (3 ms - dt/2) <= (k + 1) dt, in floats, at dt = 2 ms."""
    dt_s, gap = brian14_times(BRIAN_ERA_PARAMS)
    assert dt_s == 0.002 and gap == 0.002
    fails = [k for k in range(1000) if not (k * dt_s + gap <= (k + 1) * dt_s)]
    assert len(fails) == 26


def test_refractory_rule_is_validated():
    spec = _spec()
    with pytest.raises(ValueError, match="refractory"):
        spec.replace(refractory="brian2")
    from lsmarm.liquid import maass_liquid
    with pytest.raises(ValueError, match="exact"):
        maass_liquid(rng=0).replace(refractory="brian1.4")


@pytest.fixture(scope="module")
def runs():
    code = arm2dof_code([-12.0, -2.3], [10.0, 3.4])
    act = _inputs(code)
    out = {}
    for stp in (True, False):
        spec = _spec(stp)
        st = _setup(spec)
        for name in ("native", "reference"):
            sim = backends.get(name)(spec, code)
            sim.reset(st)
            out[(name, stp)] = sim.run(act, filtered=True)
        hold = spec.replace(refractory="hold")
        sim = backends.get("native")(hold, code)
        sim.reset(st)
        out[("hold", stp)] = sim.run(act, filtered=True)
        sim = backends.get("native")(spec, code)
        sim.reset(TrialSetup(seed=5, constants=st.constants))
        out[("own", stp)] = sim.run(act, filtered=True)
    return out


@pytest.mark.parametrize("stp", [True, False])
def test_kernel_and_reference_spike_identical(runs, stp):
    a, b = runs[("native", stp)], runs[("reference", stp)]
    assert np.array_equal(a.spikes, b.spikes)
    np.testing.assert_array_equal(a.filtered, b.filtered)


@pytest.mark.parametrize("stp", [True, False])
def test_no_hold_neurons_fire_on_consecutive_steps(runs, stp):
    """Without the hold a neuron spikes on consecutive steps (the one-step hold never lets it), and the
    rule changes the trial."""
    s = runs[("native", stp)].spikes
    h = runs[("hold", stp)].spikes
    assert (s[1:] & s[:-1]).sum() > 100
    assert (h[1:] & h[:-1]).sum() == 0
    assert not np.array_equal(s, h)


@pytest.mark.parametrize("stp", [True, False])
def test_kernel_own_reset_draws_are_the_shared_ones(runs, stp):
    """The kernel's own per-step reset value is neuron 0's entry of draw_resets' row (so supplied draws give
    the same trial)."""
    assert np.array_equal(runs[("own", stp)].spikes, runs[("native", stp)].spikes)


def test_one_reset_value_per_step():
    """Every neuron that spiked in a step starts the next step from the same reset value (reference stepper,
    no input, no noise: v after the reset is readable)."""
    from lsmarm.backends.reference import ReferenceStepper

    spec = _spec(stp=False, scale=1.0)  # i_offset 13.5-14.5 nA and 1 nA noise: spikes without input
    st = _setup(spec)
    stp_ = ReferenceStepper(spec, None, st.constants, st.noise, reset_draws=st.reset_draws)
    seen = 0
    for k in range(40):
        spk = stp_.step(np.zeros(0, dtype=np.int64))
        if spk.sum() >= 2:
            assert np.all(stp_.v[spk] == st.reset_draws[k, 0])
            seen += 1
    assert seen > 0


@pytest.mark.parametrize("stp", [True, False])
def test_brian2_spike_identical_open_loop(runs, stp):
    """Brian2 (its own schedule: threshold v > v_thresh and next_allowed <= t, reset_ta(t, first_i)) gives the
    kernel's spikes with the shared draws."""
    code = arm2dof_code([-12.0, -2.3], [10.0, 3.4])
    spec = _spec(stp)
    sim = backends.get("brian2")(spec, code)
    sim.reset(_setup(spec))
    r = sim.run(_inputs(code), filtered=True)
    assert np.array_equal(r.spikes, runs[("native", stp)].spikes)


def test_brian2_own_reset_draws_are_the_kernels():
    """Without supplied reset draws Brian2 uses the kernel's per-step draws (noise supplied: the same trial)."""
    code = arm2dof_code([-12.0, -2.3], [10.0, 3.4])
    spec = _spec(True)
    st = _setup(spec)
    own = TrialSetup(seed=st.seed, noise=st.noise, constants=st.constants)
    a = backends.get("brian2")(spec, code)
    a.reset(own)
    b = backends.get("native")(spec, code)
    b.reset(own)
    act = _inputs(code)
    assert np.array_equal(a.run(act).spikes, b.run(act).spikes)


@pytest.mark.parametrize("isa", ["avx2", "sse2"])
def test_every_instruction_set_with_dead_neurons(isa):
    """The vectorised brian1.4 neuron loop on the ``isa`` path, with 60 neurons killed (dead neurons are not
    updated and never spike), gives the numpy reference's spikes and filtered states."""
    from lsmarm import _kernel
    from lsmarm.backends.protocol import Damage
    from lsmarm.liquid import kill_neurons

    best = _kernel.lsm_set_isa("auto")
    if isa == "avx2" and best == "sse2":
        pytest.skip("this CPU has no AVX2: the avx2 kernel paths cannot run here")
    code = arm2dof_code([-12.0, -2.3], [10.0, 3.4])
    act = _inputs(code, seed=2)
    spec = _spec(stp=True)
    alive = kill_neurons(spec, 60, np.random.default_rng(3))
    st = _setup(spec, seed=7)
    st = TrialSetup(seed=st.seed, noise=st.noise, reset_draws=st.reset_draws, constants=st.constants,
                    damage=Damage(neuron_alive=alive))
    ref = backends.get("reference")(spec, code)
    ref.reset(st)
    want = ref.run(act, filtered=True)
    try:
        _kernel.lsm_set_isa(isa)
        sim = backends.get("native")(spec, code)
        sim.reset(st)
        got = sim.run(act, filtered=True)
    finally:
        _kernel.lsm_set_isa("auto")
    assert want.spikes[:, ~alive].sum() == 0 and want.spikes.sum() > 1000
    assert np.array_equal(got.spikes, want.spikes)
    np.testing.assert_array_equal(got.filtered, want.filtered)
