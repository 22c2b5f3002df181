"""The Brian2 backend's own contract: options, determinism, supplied draws, step vs run, damage."""

from __future__ import annotations

import numpy as np
import pytest

from lsmarm import equivalence as eq
from lsmarm.backends.protocol import TrialSetup
from lsmarm.liquid import Damage

from .conftest import require


@pytest.fixture(scope="module")
def b2():
    require("brian2")
    from lsmarm.backends import brian2

    return brian2


def test_target_and_options(b2):
    assert b2.resolve_target("numpy") == "numpy"
    assert b2.resolve_target("auto") in ("cython", "numpy")
    with pytest.raises(ValueError, match="target"):
        b2.resolve_target("weave")
    spec = eq.single_neuron_spec("bee", False)
    with pytest.raises(ValueError, match="unknown option"):
        b2.Brian2Backend(spec, None, colour="red")
    with pytest.raises(ValueError, match="semantics"):
        b2.Brian2Backend(spec.replace(semantics="spinnaker"), None)


def test_own_generator_is_deterministic_and_seeded(b2):
    case = eq.single_neuron_case("exact", True, "constant")
    sim = b2.Brian2Backend(case.spec, None)
    runs = []
    for seed in (5, 5, 6):
        sim.reset(TrialSetup(seed=seed))  # own noise and own reset draws
        runs.append(sim.run(case.active, record_v=True))
    np.testing.assert_array_equal(runs[0].v, runs[1].v)
    assert not np.array_equal(runs[0].v, runs[2].v)


def test_step_equals_run_and_filter(b2):
    case = eq.single_neuron_case("bee", True, "noisy", steps=30)
    sim = b2.Brian2Backend(case.spec, None)
    sim.reset(case.setup)
    whole = sim.run(case.active, record_v=True)
    sim.reset(case.setup)
    steps = np.array([sim.step(case.active[k]) for k in range(30)])
    np.testing.assert_array_equal(steps, whole.spikes)
    from lsmarm.readout import filter_states

    np.testing.assert_array_equal(whole.filtered, filter_states(whole.spikes))
    # the filter follows the steps of a run that does not return it
    sim.reset(case.setup)
    sim.run(case.active[:12], filtered=False)
    rest = sim.run(case.active[12:])
    np.testing.assert_array_equal(rest.filtered, whole.filtered[12:])


def test_supplied_arrays_are_checked(b2):
    case = eq.single_neuron_case("exact", False, "constant")
    sim = b2.Brian2Backend(case.spec, None)
    with pytest.raises(ValueError, match="noise"):
        sim.reset(TrialSetup(seed=1, noise=np.zeros((10, 3))))
    with pytest.raises(ValueError, match="reset_draws"):
        sim.reset(TrialSetup(seed=1, reset_draws=np.zeros((10, 5))))
    bee = b2.Brian2Backend(eq.single_neuron_spec("bee", False), None)
    with pytest.raises(ValueError, match="reset_draws"):
        bee.reset(TrialSetup(seed=1, reset_draws=np.zeros((10, 1))))


def test_damage_kills_neurons_and_synapses(b2):
    case = eq.single_neuron_case("bee", True, "constant")
    sim = b2.Brian2Backend(case.spec, None)
    setup = case.setup
    sim.reset(TrialSetup(seed=1, noise=setup.noise, constants=setup.constants,
                         damage=Damage(neuron_alive=np.array([False, True]))))
    r = sim.run(case.active, record_v=True)
    assert r.spikes[:, 0].sum() == 0 and np.all(r.v[:, 0] == setup.constants.v_init[0])
    sim.reset(TrialSetup(seed=1, noise=setup.noise, constants=setup.constants,
                         damage=Damage(synapse_alive=np.array([False]))))
    cut = sim.run(case.active)
    sim.reset(setup)
    intact = sim.run(case.active)
    # without its synapse the post neuron fires like the (identical) pre neuron
    np.testing.assert_array_equal(cut.spikes[:, 1], cut.spikes[:, 0])
    assert not np.array_equal(intact.spikes[:, 1], intact.spikes[:, 0])


def test_first_compile_cost_is_reported(b2):
    case = eq.single_neuron_case("bee", False, "constant")
    sim = b2.Brian2Backend(case.spec, None)
    sim.reset(case.setup)
    sim.run(case.active)
    t = sim.timings
    assert t["target"] in ("cython", "numpy") and t["first_run_s"] > 0 and t["build_s"] > 0
    assert any(r["semantics"] == "bee" for r in b2.compile_report())
