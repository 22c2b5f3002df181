"""Adapter from an equivalence :class:`~lsmarm.equivalence.Case` to the numpy reference steppers of
:mod:`lsmarm.backends.reference` (the readable twins of the kernel's arithmetic)."""

from __future__ import annotations

from lsmarm.backends.protocol import TrialResult
from lsmarm.readout import filter_states


def reference_run(reference, case) -> TrialResult:
    """Run ``case`` with the reference stepper of its semantics; returns spikes, v (mV) and filter."""
    st = case.setup
    spikes, v = reference.step_trial(case.spec, case.code, case.active, st.constants, st.noise,
                                     reset_draws=st.reset_draws, damage=st.damage)
    return TrialResult(spikes=spikes, filtered=filter_states(spikes, case.spec.params.dt), v=v)
