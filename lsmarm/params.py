"""Model parameters: LIF neurons (PyNN names and units), liquid connectivity, STP, delays, step semantics.

Units: ms, mV, nA, nF (so nA / nF = mV / ms). Defaults are the thesis's (Tables 2.1 and 2.2) with the
numbers its code used where text and code differ (the author's published code: the Bee simulator,
github ricardodeazambuja/Bee, BEE/src/BEE.c, for chapters 4-7; the IJCNN2017 repository's Brian 1.4
scripts for chapter 3).

Step semantics (the one place every backend reads them from):

``"bee"`` -- the thesis-era C simulator Bee (chapters 4-7), one step of ``dt`` in this exact order:
    1. synaptic currents decay by forward Euler: ``ie += -ie/tau_syn_E*dt; ii += -ii/tau_syn_I*dt``;
    2. the spikes flagged in the previous step are delivered: each target gets ``w`` added to
       ``ie`` (excitatory pre) or ``ii`` (inhibitory pre; ``w`` is negative);
    3. this step's external input weights are added to ``ie``;
    4. per neuron: if ``v >= v_thresh`` (``v`` as the previous step left it) the neuron spikes now:
       ``v = v_reset_i`` and ``timer = tau_refrac``; then the noise current is drawn;
       if ``timer > 0``: ``v = v_reset_i``, else
       ``v += ((ie + ii + i_offset_i + noise)/cm + (v_rest - v)/tau_m) * dt``;
       ``v`` is clamped to ``[-v_thresh, v_thresh]``; ``timer = max(timer, 0) - dt``.
    ``v_reset_i`` is fixed per neuron for the trial; no STP, no transmission delays.

``"exact"`` -- the chapter-3 Brian 1.4 integration: the linear LIF + exponential synapse system is
    integrated exactly over the step with the currents piecewise constant. Step k:
    1. unless held: ``v = v_rest + (v - v_rest) Pmm + ie Pme + ii Pmi + (i_offset + noise) Pmc``;
       ``ie *= Pee; ii *= Pii`` (the exact propagators over dt);
    2. spike if ``v > v_thresh`` (strict, after the update);
    3. (Brian's synapse slot) the spikes of step ``k - d`` are delivered for ``d = dmax .. 0``
       (ascending pre, spec order; Tsodyks-Markram at delivery time ``t = k dt`` when ``spec.stp``),
       then this step's external input;
    4. spiking neurons reset (to a value redrawn at every spike when ``spec.v_reset_per_spike``, else
       to ``v_reset_i``) and are held one step.
    Transmission delays in whole steps (Brian 1.4 truncation by default, ``int(d/dt)``, so 0 steps at
    2 ms; Brian2 rounding ``int(d/dt + 0.5)`` as an option); optional Tsodyks-Markram STP.

``"spinnaker"`` -- float64 model of sPyNNaker 7.4.1's IF_curr_exp tick (neural_modelling c_main.c,
    neuron_impl_standard.h, neuron_model_lif_impl.h, exp_synapse_utils.h; see :mod:`spinnaker`). Tick k:
    1. ring-buffer input: ``isyn += rb * init`` (``init = (tau_syn/dt)(1 - exp(-dt/tau_syn))``);
    2. if ``timer <= 0``: ``alpha = (ie + ii + i_offset + noise) R + v_rest`` (``R = tau_m/cm``),
       ``v = alpha - exp(-dt/tau_m) (alpha - v)``; else ``timer -= 1``;
    3. spike if ``v >= v_thresh``: ``v = v_reset_i``, ``timer = ceil(tau_refrac/dt)`` ticks;
    4. ``isyn *= exp(-dt/tau_syn)``.
    The spikes of tick k land at ``k + max(1, d)``; this step's input lands at ``k + 1``. No clamp, no
    STP (refused).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

SEMANTICS = ("bee", "exact", "spinnaker")
DELAY_RULES = ("truncate", "round")
CONNECTION_TYPES = ("EE", "EI", "IE", "II")


def _check_range(name: str, value: Any, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, hi_open: bool = False) -> None:
    """Raise ``ValueError`` naming ``name``, the value and the allowed range when out of it."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if math.isnan(x):
        raise ValueError(f"{name} must be a number, got NaN")
    bad = ((lo is not None and (x <= lo if lo_open else x < lo))
           or (hi is not None and (x >= hi if hi_open else x > hi)))
    if bad or math.isinf(x):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise ValueError(f"{name}={value!r} is out of range; allowed {lb}{lo_s}, {hi_s}{rb}")


def _check_interval(name: str, value: Any, lo: float | None = None, hi: float | None = None) -> tuple:
    """Validate a (low, high) pair with low <= high inside [lo, hi]; return it as floats."""
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (low, high) pair, got {value!r}") from None
    _check_range(f"{name}[0]", a, lo, hi)
    _check_range(f"{name}[1]", b, lo, hi)
    if a > b:
        raise ValueError(f"{name}={value!r}: low must be <= high")
    return (a, b)


@dataclass(frozen=True)
class LIFParams:
    """Leaky integrate-and-fire neuron parameters, PyNN ``IF_curr_exp`` names and units.

    tau_m: membrane time constant (ms). cm: membrane capacitance (nF). tau_syn_E / tau_syn_I:
    excitatory / inhibitory synaptic current time constants (ms). v_rest, v_thresh (mV).
    v_reset: range (mV) a neuron's reset voltage is drawn from. v_init: range (mV) of initial v.
    tau_refrac_E / tau_refrac_I: refractory periods of excitatory / inhibitory neurons (ms).
    i_offset: range (nA) of the per-neuron constant bias current. i_noise: standard deviation (nA)
    of the Gaussian noise current drawn fresh every step for every neuron (not scaled by dt).
    dt: time step (ms).
    """

    tau_m: float = 30.0
    cm: float = 30.0
    tau_syn_E: float = 3.0
    tau_syn_I: float = 6.0
    v_rest: float = 0.0
    v_thresh: float = 15.0
    v_reset: tuple = (13.8, 14.49)
    v_init: tuple = (13.5, 14.9)
    tau_refrac_E: float = 3.0
    tau_refrac_I: float = 2.0
    i_offset: tuple = (13.5, 14.5)
    i_noise: float = 1.0
    dt: float = 2.0

    def __post_init__(self) -> None:
        for name in ("tau_m", "cm", "tau_syn_E", "tau_syn_I", "dt"):
            _check_range(name, getattr(self, name), 0.0, 1e6, lo_open=True)
        _check_range("v_rest", self.v_rest, -1e3, 1e3)
        _check_range("v_thresh", self.v_thresh, self.v_rest, 1e3, lo_open=True)
        for name in ("tau_refrac_E", "tau_refrac_I"):
            _check_range(name, getattr(self, name), 0.0, 1e6)
        _check_range("i_noise", self.i_noise, 0.0, 1e6)
        object.__setattr__(self, "v_reset", _check_interval("v_reset", self.v_reset, -1e3, self.v_thresh))
        object.__setattr__(self, "v_init", _check_interval("v_init", self.v_init, -1e3, 1e3))
        object.__setattr__(self, "i_offset", _check_interval("i_offset", self.i_offset, -1e6, 1e6))

    def replace(self, **changes: Any) -> "LIFParams":
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)


def _default_C() -> dict:
    return {"EE": 0.3, "EI": 0.2, "IE": 0.4, "II": 0.1}


def _default_A() -> dict:
    return {"EE": 70.0, "EI": 150.0, "IE": -47.0, "II": -47.0}


def _default_U() -> dict:
    return {"EE": 0.5, "EI": 0.05, "IE": 0.25, "II": 0.32}


def _default_D() -> dict:
    return {"EE": 1.1, "EI": 0.125, "IE": 0.7, "II": 0.144}


def _default_F() -> dict:
    return {"EE": 0.05, "EI": 1.2, "IE": 0.02, "II": 0.06}


def _default_delay() -> dict:
    return {"EE": 1.5, "EI": 0.8, "IE": 0.8, "II": 0.8}


@dataclass(frozen=True)
class ConnectionParams:
    """Maass-2002 distance-dependent connectivity (thesis Table 2.2, as the code ran it).

    C: connection-probability scale per type (first letter = pre). A: mean weight (nA; negative for
    inhibitory pre). lam: the length constant lambda (grid units), p = C exp(-(D/lam)^2).
    cutoff: pairs with p below it are skipped (0 disables). weight_sd: SD of the weight as a fraction
    of A. U, D, F: Tsodyks-Markram means per type (U dimensionless, D and F in ms as the chapter-3 code
    used them). delay: nominal transmission delays (ms).
    """

    C: dict = field(default_factory=_default_C)
    A: dict = field(default_factory=_default_A)
    lam: float = 1.2
    cutoff: float = 0.01
    weight_sd: float = 0.5
    U: dict = field(default_factory=_default_U)
    D: dict = field(default_factory=_default_D)
    F: dict = field(default_factory=_default_F)
    delay: dict = field(default_factory=_default_delay)

    def __post_init__(self) -> None:
        for tname in ("C", "A", "U", "D", "F", "delay"):
            table = getattr(self, tname)
            if set(table) != set(CONNECTION_TYPES):
                raise ValueError(f"{tname} must have exactly the keys {CONNECTION_TYPES}, got {sorted(table)}")
            for k in CONNECTION_TYPES:
                v = table[k]
                if tname == "C":
                    _check_range(f"C[{k}]", v, 0.0, 1.0)
                elif tname == "A":
                    _check_range(f"A[{k}]", v, -1e6, 1e6)
                elif tname == "U":
                    _check_range(f"U[{k}]", v, 0.0, 1.0)
                else:
                    _check_range(f"{tname}[{k}]", v, 0.0, 1e6)
        _check_range("lam", self.lam, 0.0, 1e3, lo_open=True)
        _check_range("cutoff", self.cutoff, 0.0, 1.0)
        _check_range("weight_sd", self.weight_sd, 0.0, 10.0)

    def replace(self, **changes: Any) -> "ConnectionParams":
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)


def check_semantics(semantics: str) -> str:
    """Return ``semantics`` if it is one of :data:`SEMANTICS`, else raise ``ValueError``."""
    if semantics not in SEMANTICS:
        raise ValueError(f"semantics={semantics!r} is not allowed; choose one of {SEMANTICS}")
    return semantics


def check_delay_rule(rule: str) -> str:
    """Return ``rule`` if it is one of :data:`DELAY_RULES`, else raise ``ValueError``."""
    if rule not in DELAY_RULES:
        raise ValueError(f"delay_rule={rule!r} is not allowed; choose one of {DELAY_RULES}")
    return rule


def delay_steps(delay_ms, dt: float, rule: str = "truncate"):
    """Transmission delays (ms) to whole steps: Brian 1.4 ``int(d/dt)`` or Brian2 ``int(d/dt + 0.5)``."""
    import numpy as np

    check_delay_rule(rule)
    d = np.asarray(delay_ms, dtype=np.float64) / dt
    if rule == "round":
        d = d + 0.5
    return d.astype(np.int64)


BEE_PARAMS = LIFParams()
"""Chapters 4-7: Bee's neuron as the author ran it (github ricardodeazambuja/Bee, BEE/src/BEE.c; thesis
section 5.2.2)."""

BRIAN_ERA_PARAMS = LIFParams(v_reset=(13.8, 14.5))
"""Chapter 3 (thesis section 3.2.3; the author's IJCNN2017 scripts): reset redrawn from U[13.8, 14.5] mV
at every spike."""
