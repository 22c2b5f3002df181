"""The chapter-3 torque-driven arm's closed loop: the kernel's C++ fast path against the generic host path (the
same spikes; the same arm integration bit for bit), the arm's RK4 against scipy's solve_ivp, and the
fast path's use by the native backend."""

import numpy as np
import pytest

from lsmarm import backends
from lsmarm.backends import ClosedLoopTask, TrialSetup
from lsmarm.backends.hostloop import run_stepwise
from lsmarm.encoding import arm2dof_code
from lsmarm.liquid import brian_era_liquid
from lsmarm.params import BRIAN_ERA_PARAMS
from lsmarm.robots.planar2dof import ReachInputMap, TorquePlant, simulate, teacher

NB = backends.get("native")


def _spec(rule, stp):
    p = BRIAN_ERA_PARAMS
    p = p.replace(i_noise=0.1, i_offset=(1.35, 1.45))
    return brian_era_liquid(93200, p, stp=stp, refractory=rule)


def _task(readout, line=1, steps=250, delay=100, substeps=2):
    tch = {n: teacher(n) for n in (1, 2, 3, 4)}
    taus = np.concatenate([t.tau for t in tch.values()])
    code = arm2dof_code(taus.min(0), taus.max(0))
    t = tch[line]
    return ClosedLoopTask(code=code, readouts=[readout], bias=np.zeros(2), range_=np.ones(2), start=np.zeros(2),
                          steps=steps, mode="single", plant=TorquePlant(t.q[0], substeps=substeps),
                          input_map=ReachInputMap(np.tile(t.xy[-1], (steps, 1)), delay))


@pytest.mark.parametrize("rule", ["brian1.4", "hold"])
@pytest.mark.parametrize("stp", [True, False])
def test_kernel_torque_loop_matches_the_host_path(rule, stp):
    """Same spikes for a whole 250-step trial; torques and arm states agree to the rounding of the readout's
    dot product (the kernel's 8 partial sums against numpy's)."""
    spec = _spec(rule, stp)
    rng = np.random.default_rng(3)
    task = _task((rng.normal(0.0, 0.02, (2, 600)), np.array([0.1, -0.05])))
    st = [TrialSetup(seed=11)]
    fast = NB.closed_loop([spec], task, st, record_spikes=True)
    host = run_stepwise(NB, [spec], task, st, record_spikes=True)
    assert np.array_equal(fast.spikes[0], host.spikes[0])
    assert fast.spikes[0].sum() > 1000
    np.testing.assert_allclose(fast.command, host.command, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.state, host.state, rtol=0, atol=1e-10)
    assert np.abs(fast.state[-1, :2] - fast.state[0, :2]).max() > 1e-3


def test_kernel_arm_integration_is_the_pythons_bit_for_bit():
    """With a readout of zeros the torque is its intercept exactly on both paths, so the arm states must be
    the same bits: the C++ RK4 repeats planar2dof._rk4_step's operations."""
    spec = _spec("brian1.4", True)
    task = _task((np.zeros((2, 600)), np.array([2.5, -0.7])), substeps=3)
    st = [TrialSetup(seed=4)]
    fast = NB.closed_loop([spec], task, st, record_spikes=True)
    host = run_stepwise(NB, [spec], task, st, record_spikes=True)
    assert np.array_equal(fast.command, host.command)
    assert np.array_equal(fast.state, host.state)
    assert np.array_equal(fast.spikes[0], host.spikes[0])
    assert np.array_equal(fast.state[1], fast.state[0])  # the step-0 torque never drives the arm


def test_the_fast_path_is_used_and_batches_do_not_change_trials():
    spec = _spec("brian1.4", True)
    rng = np.random.default_rng(5)
    task = _task((rng.normal(0.0, 0.02, (2, 600)), np.zeros(2)), steps=80, delay=10)
    setups = [[TrialSetup(seed=s)] for s in (1, 2, 3)]
    batch = NB.batch_closed_loop([spec], task, setups, threads=2, record_outputs=True)
    for b, st in enumerate(setups):
        one = NB.closed_loop([spec], task, st)
        assert np.array_equal(one.command, batch[b].command) and np.array_equal(one.state, batch[b].state)
        assert np.array_equal(batch[b].outputs[:, 0], batch[b].command[1:])
    assert not np.array_equal(batch[0].command, batch[1].command)


def test_rk4_matches_solve_ivp_over_a_whole_trajectory():
    """The arm as chapter 3 integrates it (2 RK4 steps per 2 ms step, torque held) against scipy's solve_ivp
    at tight tolerance over line 1's 250 teacher torques: under 1e-9 rad."""
    from scipy.integrate import solve_ivp

    from lsmarm.robots.planar2dof import forward_dynamics

    t = teacher(1)
    q, qd = simulate(t.q[0], np.zeros(2), t.tau, substeps=2)
    y = np.concatenate([t.q[0], np.zeros(2)])
    for k, tau in enumerate(t.tau):
        sol = solve_ivp(lambda _, s: np.concatenate([s[2:], forward_dynamics(s[:2], s[2:], tau)]), (0.0, 0.002), y,
                        method="DOP853", rtol=1e-13, atol=1e-13)
        y = sol.y[:, -1]
        assert np.abs(y[:2] - q[k + 1]).max() < 1e-9, k


@pytest.mark.parametrize("stp", [True, False])
def test_brian2_whole_chapter3_trial_matches_the_kernels_c_loop(stp):
    """A whole 250-step chapter-3 closed-loop trial (the brian1.4 rule, shared noise and reset draws): Brian2
    through its network operation and the kernel's C++ loop give the same spikes, the torques to rounding."""
    from lsmarm.backends.native import draw_noise, draw_resets
    from lsmarm.liquid import trial_constants

    spec = _spec("brian1.4", stp)
    rng = np.random.default_rng(3)
    task = _task((rng.normal(0.0, 0.02, (2, 600)), np.array([0.1, -0.05])))
    st = [TrialSetup(seed=21, noise=draw_noise(21, 250, 600, spec.params.i_noise),
                     reset_draws=draw_resets(21, 250, 600, spec.params.v_reset),
                     constants=trial_constants(spec, np.random.default_rng(21)))]
    fast = NB.closed_loop([spec], task, st, record_spikes=True)
    b2 = backends.get("brian2").closed_loop([spec], task, st, record_spikes=True)
    assert np.array_equal(fast.spikes[0], b2.spikes[0])
    np.testing.assert_allclose(fast.command, b2.command, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.state, b2.state, rtol=0, atol=1e-10)


def test_bench_has_the_chapter3_row(tmp_path):
    """make bench times the 250-step chapter-3 closed loop against its floor (the numbers are not asserted)."""
    import json

    from lsmarm import bench

    assert bench.main(["--backends", "native", "--cases", "closed_ch3_250", "--runs", "1", "--out", str(tmp_path)]) == 0
    by = {(r["case"], r["backend"]): r for r in json.loads((tmp_path / "bench.json").read_text())}
    r = by["closed_ch3_250", "native"]
    assert r["ms_per_trial"] > 0 and r["floor_ratio"] > 0 and by["closed_ch3_250", "floor"]["ms_per_trial"] > 0
