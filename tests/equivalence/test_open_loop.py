"""Issue 4 parts 1 and 2: single neurons and full 600-neuron liquids, open loop, shared noise.

Every backend is compared with the numpy reference stepper (when :mod:`lsmarm.backends.reference` is
present) and with every other selected backend: identical spike steps, v within 1e-9 V (1e-6 mV).
The differences that remain are operation order only (Brian2 in SI units with symbolically
simplified expressions, the kernel in ms/mV/nA with precomputed propagators); see lsmarm.equivalence.
"""

from __future__ import annotations

import numpy as np
import pytest

from lsmarm import equivalence as eq

from .conftest import cached, require

SINGLE = [(s, syn, c) for s in eq.SEMANTICS for syn in (False, True) for c in eq.CURRENTS]
SINGLE_IDS = [f"{s}-{'synapse' if syn else 'alone'}-{c}" for s, syn, c in SINGLE]


def single(backend, sem, syn, cur):
    require(backend)
    case = cached(("case", sem, syn, cur), lambda: eq.single_neuron_case(sem, syn, cur))
    return case, cached((backend, "single", sem, syn, cur), lambda: eq.run_case(backend, case))


def liquid(backend, sem):
    require(backend)
    case = cached(("case", sem, "liquid"), lambda: eq.liquid_case(sem))
    return case, cached((backend, "liquid", sem), lambda: eq.run_case(backend, case))


def assert_equivalent(a, b, label):
    c = eq.compare_results(a, b)
    assert c["spikes_equal"], f"{label}: {c['spike_diffs']} neuron-steps differ, first at step {c['first_diff_step']}"
    assert c["max_dv_mV"] <= eq.V_TOL_MV, f"{label}: max |dv| = {c['max_dv_mV']:.3e} mV > 1e-9 V"
    return c


@pytest.mark.parametrize("sem,syn,cur", SINGLE, ids=SINGLE_IDS)
def test_single_neuron_backends_agree(backend_pair, sem, syn, cur):
    a_name, b_name = backend_pair
    case, a = single(a_name, sem, syn, cur)
    _, b = single(b_name, sem, syn, cur)
    assert a.spikes.sum() > 0, "the case must make the neuron fire"
    if syn:
        assert a.spikes[:, 1].sum() > 0
    assert_equivalent(a, b, f"{case.name} {a_name} vs {b_name}")


@pytest.mark.parametrize("sem,syn,cur", SINGLE, ids=SINGLE_IDS)
def test_single_neuron_matches_reference(reference, backend, sem, syn, cur):
    from .reference import reference_run

    case, res = single(backend, sem, syn, cur)
    ref = cached(("reference", "single", sem, syn, cur), lambda: reference_run(reference, case))
    assert_equivalent(res, ref, f"{case.name} {backend} vs reference")


@pytest.mark.parametrize("sem", eq.SEMANTICS)
def test_liquid_rasters_backends_agree(backend_pair, sem):
    a_name, b_name = backend_pair
    case, a = liquid(a_name, sem)
    _, b = liquid(b_name, sem)
    steps = {"bee": 1000, "exact": 250}[sem]
    assert a.spikes.shape == (steps, 600)
    rate = eq.firing_rate_hz(a.spikes)
    assert 20 < rate < 200, f"implausible mean rate {rate:.1f} Hz"
    assert_equivalent(a, b, f"{case.name} {a_name} vs {b_name}")


@pytest.mark.parametrize("sem", eq.SEMANTICS)
def test_liquid_rasters_match_reference(reference, backend, sem):
    from .reference import reference_run

    case, res = liquid(backend, sem)
    ref = cached(("reference", "liquid", sem), lambda: reference_run(reference, case))
    assert_equivalent(res, ref, f"{case.name} {backend} vs reference")


def test_exact_liquid_case_exercises_stp_and_delays():
    """The chapter-3 case really has STP and 1-step delays (EE 1.5 ms rounded), not only 0-step ones."""
    case = cached(("case", "exact", "liquid"), lambda: eq.liquid_case("exact"))
    d = case.spec.delay_steps()
    assert case.spec.stp and set(np.unique(d)) == {0, 1}
    assert case.setup.reset_draws is not None and case.spec.v_reset_per_spike
