"""Brian2 and the SpiNNaker emulator against the kernel with varied parameters: tau_m != cm,
tau_syn_I != 2 tau_syn_E, v_rest != 0 and dt = 1 ms (every other test of theirs uses Bee's neuron,
where tau_m = cm = 30, so swapping the two survived everything)."""

import dataclasses

import numpy as np
import pytest

from lsmarm import backends
from lsmarm.backends import TrialSetup
from lsmarm.encoding import baxter_code
from lsmarm.liquid import trial_constants

VARIED = dict(tau_m=20.0, cm=0.5, tau_syn_E=4.0, tau_syn_I=9.0, v_rest=-1.0, dt=1.0)


def _varied(spec, semantics):
    p = dataclasses.replace(spec.params, **VARIED)
    return spec.replace(params=p, semantics=semantics, weight=spec.weight * (0.5 / 30.0))


def _inputs(code, T, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, T)[:, None]
    vals = 0.8 * np.sin(t + np.arange(4)[None, :]) + 0.02 * rng.standard_normal((T, 4))
    return code.indices(vals)


def _setup(spec, T, seed):
    noise = np.random.default_rng(seed).standard_normal((T, spec.n)) * (0.5 / 30.0)
    return TrialSetup(seed=seed, noise=noise, constants=trial_constants(spec, np.random.default_rng(seed + 1)))


def test_brian2_matches_the_kernel_with_varied_parameters(bee_spec):
    spec = _varied(bee_spec, "bee")
    code = baxter_code()
    T = 200
    act, st = _inputs(code, T), _setup(spec, T, 8)
    runs = {}
    for name in ("native", "brian2"):
        b = backends.get(name)(spec, code)
        b.reset(st)
        runs[name] = b.run(act, record_v=True)
    a, b = runs["native"], runs["brian2"]
    assert 0.005 < a.spikes.mean() < 0.5
    np.testing.assert_array_equal(a.spikes, b.spikes)
    np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-6)  # mV: Brian2 computes in SI units


def test_emulator_follows_the_float_model_with_varied_parameters(bee_spec):
    spec = _varied(bee_spec, "spinnaker")
    code = baxter_code()
    T = 200
    act, st = _inputs(code, T), _setup(spec, T, 9)
    nb = backends.get("native")(spec, code, semantics="spinnaker")
    nb.reset(st)
    f = nb.run(act, record_v=True)
    eb = backends.get("spinnaker")(spec, code)
    eb.reset(st)
    e = eb.run(act, record_v=True)
    diff = (f.spikes != e.spikes).any(axis=1)
    first = int(np.argmax(diff)) if diff.any() else T
    assert 0.005 < f.spikes.mean() < 0.5
    # measured: no spike differs in the 200 ticks and |dv| stays at one s16.15 quantum (1.5e-5 mV); the
    # bounds allow a flipped spike late in the trial, not a wrong constant (which moves v by millivolts)
    assert first >= 150
    assert np.abs(f.v[:first] - e.v[:first]).max() < 1e-3
    assert abs(f.spikes.mean() - e.spikes.mean()) < 0.01 * f.spikes.mean()
