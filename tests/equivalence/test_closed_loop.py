"""Issue 4 part 3: a closed-loop square trial with a trained readout and shared noise gives the same
joint trajectory on every backend (identical rasters; commands within 1e-9 rad -- the readout's dot
product is summed in a different order by the kernel and by numpy, see the :mod:`lsmarm.backends.native`
docstring)."""

from __future__ import annotations

import numpy as np
import pytest

from lsmarm import equivalence as eq

from .conftest import cached, require


def loop(backend, steps=1000, mode="single", n_liquids=1):
    require(backend)
    return cached((backend, "closed", steps, mode, n_liquids),
                  lambda: eq.closed_loop_case(backend, steps=steps, mode=mode, n_liquids=n_liquids))


def assert_same_loop(a, b, label):
    assert a.command.shape == b.command.shape
    for li, (sa, sb) in enumerate(zip(a.spikes, b.spikes)):
        diff = sa != sb
        assert not diff.any(), (f"{label}: liquid {li} rasters differ in {diff.sum()} neuron-steps, first at "
                                f"step {np.nonzero(diff.any(1))[0][0]}")
    d = float(np.abs(a.command - b.command).max())
    assert d <= eq.COMMAND_TOL_RAD, f"{label}: commands differ by {d:.3e} rad"
    np.testing.assert_allclose(a.outputs, b.outputs, rtol=0, atol=eq.COMMAND_TOL_RAD)


def test_closed_loop_square_backends_agree(backend_pair):
    a_name, b_name = backend_pair
    a, b = loop(a_name), loop(b_name)
    assert a.command.shape == (1001, 4)
    # the loop must actually move: the trained readout follows the square's joints
    assert np.ptp(a.command, axis=0).max() > 0.05
    assert_same_loop(a, b, f"{a_name} vs {b_name}")


@pytest.mark.parametrize("mode", ["parallel", "serial", "monolithic"])
def test_closed_loop_ensemble_backends_agree(backend_pair, mode):
    a_name, b_name = backend_pair
    a = loop(a_name, 2000, mode, 5)
    b = loop(b_name, 2000, mode, 5)
    assert_same_loop(a, b, f"{mode} {a_name} vs {b_name}")
