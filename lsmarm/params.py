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
    The refractoriness of lines 1 and 4 is ``spec.refractory``: ``"hold"`` (the above; the thesis's text,
    Table 2.1's 3 / 2 ms, read as a one-step hold at dt = 2 ms) or ``"brian1.4"``, the rule the chapter-3
    runs had (Brian 1.4.4's NeuronGroup with the author's string reset: brian/neurongroup.py update,
    brian/reset.py StringReset): no hold -- every live neuron integrates at every step (line 1 always);
    a spike of step k needs ``v > v_thresh`` and ``next_allowed <= k dt_s`` (``dt_s = dt * 0.001``, the
    clock's time in seconds), and an allowed spike sets ``next_allowed = k dt_s + (max(tau_refrac) * 0.001
    - dt_s / 2)`` (initially -1), the same float expressions as Brian 1.4's (at dt = 2 ms the test fails
    for 26 of the first 1000 steps after a spike on the previous step); a suppressed crossing is neither
    delivered nor reset. Line 4: spiking neurons are not held; with ``spec.v_reset_per_spike`` every
    neuron spiking in step k resets to ONE value drawn for the step (the draw of neuron 0 of that step's
    row), else to ``v_reset_i``.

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
import numbers
from dataclasses import dataclass, field
from typing import Any

SEMANTICS = ("bee", "exact", "spinnaker")
REFRACTORY_RULES = ("hold", "brian1.4")
"""Refractoriness of the ``exact`` semantics (see the module docstring)."""
DELAY_RULES = ("truncate", "round")
CONNECTION_TYPES = ("EE", "EI", "IE", "II")

# Physically sensible ranges (the edges check them: LIFParams, ConnectionParams, LiquidSpec, TrialSetup).
# The neuron's voltages, currents, capacitance and time constants are those of the SpiNNaker description
# (spinnaker.description.PARAM_RANGES); all are generous beside the project's liquids (Bee: tau_m = cm = 30,
# i_offset ~14 nA, weights ~50-600 nA, dt = 2 ms; the tests: tau_m 20-100 ms, cm 0.001-0.5 nF, dt
# 0.001-2 ms). Within them no simulator's arithmetic overflows (the kernel allows values up to 1e12,
# native/lsm.hpp), except the bee semantics' forward Euler when dt > 2 tau_syn, which the trial's
# non-finite check stops (lsmarm.backends.native).
VOLTAGE_MV = (-1000.0, 1000.0)
"""Membrane potentials (mV): biology spans about -100..+60 mV, Bee's shifted scale 0..15 mV."""
TIME_CONSTANT_MS = (0.01, 1e4)
"""tau_m, tau_syn_E, tau_syn_I (ms), the interval (0.01, 10000] (open below): faster than any membrane or
synapse, slower than any."""
CAPACITANCE_NF = (1e-3, 1e3)
"""cm (nF): 1 pF to 1 uF (Bee's neuron: 30 nF)."""
REFRACTORY_MS = (0.0, 1e4)
"""tau_refrac (ms)."""
TIME_STEP_MS = (1e-3, 100.0)
"""dt (ms): 1 us to 100 ms."""
CURRENT_NA = (-1e3, 1e3)
"""Bias currents i_offset (nA): 1 uA either way (Bee: about 14 nA)."""
NOISE_SIGMA_NA = (0.0, 1e3)
"""Standard deviation of the noise current (nA): i_noise, TrialSetup.noise_sigma (Bee: 1 nA)."""
NOISE_NA = (-1e5, 1e5)
"""Values of a supplied noise array (nA): 100 standard deviations of the largest allowed noise."""
WEIGHT_NA = (-1e5, 1e5)
"""Synaptic weights and their means A (nA): 100 uA either way (Bee's largest mean is 150 nA)."""
DELAY_MS = (0.0, 1e4)
"""Transmission delays (ms)."""
STP_U = (0.0, 10.0)
"""Tsodyks-Markram U (dimensionless; the chapter-3 draws |N(U, U/2)| exceed 1)."""
STP_TIME_MS = (0.0, 1e5)
"""Tsodyks-Markram D and F (ms)."""


def _real(name: str, value: Any) -> float:
    """``value`` as a float when it is a real number (int, float or numpy real; not bool, str or complex),
    else ``ValueError`` naming ``name``."""
    if type(value) is float:
        x = value
    elif isinstance(value, numbers.Real) and not isinstance(value, bool) and type(value).__name__ != "bool_":
        try:
            x = float(value)
        except OverflowError:  # an integer beyond float: out of every range
            x = math.inf if value > 0 else -math.inf
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a real number, got {value!r}") from None
    else:
        raise ValueError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    if math.isnan(x):
        raise ValueError(f"{name} must be a number, got NaN")
    return x


def _check_range(name: str, value: Any, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, hi_open: bool = False, unit: str = "") -> float:
    """``value`` as a float; ``ValueError`` naming ``name``, the value and the allowed range when it is not a
    real number in the range (infinity never is)."""
    x = _real(name, value)
    bad = ((lo is not None and (x <= lo if lo_open else x < lo))
           or (hi is not None and (x >= hi if hi_open else x > hi)))
    if bad or math.isinf(x):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        u = f" {unit}" if unit else ""
        shown = repr(value) if len(repr(value)) <= 40 else f"{x:g}"
        raise ValueError(f"{name}={shown} is out of range; allowed {lb}{lo_s}, {hi_s}{rb}{u}")
    return x


def _check_interval(name: str, value: Any, lo: float | None = None, hi: float | None = None,
                    unit: str = "") -> tuple:
    """Validate a (low, high) pair with low <= high inside [lo, hi]; return it as floats."""
    items = None
    if not isinstance(value, (str, bytes, dict, set, frozenset)):
        try:
            items = list(value)
        except TypeError:
            pass
    if items is None or len(items) != 2:
        raise ValueError(f"{name} must be a (low, high) pair, got {value!r}")
    a = _check_range(f"{name}[0]", items[0], lo, hi, unit=unit)
    b = _check_range(f"{name}[1]", items[1], lo, hi, unit=unit)
    if a > b:
        raise ValueError(f"{name}={value!r}: low must be <= high")
    return (a, b)


@dataclass(frozen=True)
class LIFParams:
    """Leaky integrate-and-fire neuron parameters, PyNN ``IF_curr_exp`` names and units.

    Every field is a real number (int or float, stored as float; not a string, bool or complex) inside
    its range, else ``ValueError`` names the field and the range:

    - tau_m: membrane time constant, (0.01, 10000] ms.
    - cm: membrane capacitance, [0.001, 1000] nF.
    - tau_syn_E / tau_syn_I: excitatory / inhibitory synaptic current time constants, (0.01, 10000] ms.
    - v_rest: resting potential, [-1000, 1000] mV. v_thresh: threshold, (v_rest, 1000] mV.
    - v_reset: range (low, high) a neuron's reset voltage is drawn from, within [-1000, v_thresh] mV.
    - v_init: range of the initial v, within [-1000, 1000] mV.
    - tau_refrac_E / tau_refrac_I: refractory periods of excitatory / inhibitory neurons, [0, 10000] ms.
    - i_offset: range of the per-neuron constant bias current, within [-1000, 1000] nA.
    - i_noise: standard deviation of the Gaussian noise current drawn fresh every step for every
      neuron (not scaled by dt), [0, 1000] nA.
    - dt: time step, [0.001, 100] ms.

    (The module's ``*_MS`` / ``*_MV`` / ``*_NA`` / ``*_NF`` constants hold the ranges and their reasons.)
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
        def put(name, value):
            object.__setattr__(self, name, value)

        for name in ("tau_m", "tau_syn_E", "tau_syn_I"):
            put(name, _check_range(name, getattr(self, name), *TIME_CONSTANT_MS, lo_open=True, unit="ms"))
        put("cm", _check_range("cm", self.cm, *CAPACITANCE_NF, unit="nF"))
        put("dt", _check_range("dt", self.dt, *TIME_STEP_MS, unit="ms"))
        put("v_rest", _check_range("v_rest", self.v_rest, *VOLTAGE_MV, unit="mV"))
        put("v_thresh", _check_range("v_thresh", self.v_thresh, self.v_rest, VOLTAGE_MV[1], lo_open=True, unit="mV"))
        for name in ("tau_refrac_E", "tau_refrac_I"):
            put(name, _check_range(name, getattr(self, name), *REFRACTORY_MS, unit="ms"))
        put("i_noise", _check_range("i_noise", self.i_noise, *NOISE_SIGMA_NA, unit="nA"))
        put("v_reset", _check_interval("v_reset", self.v_reset, VOLTAGE_MV[0], self.v_thresh, unit="mV"))
        put("v_init", _check_interval("v_init", self.v_init, *VOLTAGE_MV, unit="mV"))
        put("i_offset", _check_interval("i_offset", self.i_offset, *CURRENT_NA, unit="nA"))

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

    Tables are dicts keyed by :data:`CONNECTION_TYPES` (first letter = pre) of real numbers (stored as
    floats), each in its range, else ``ValueError`` naming the entry and the range:

    - C: connection-probability scale, [0, 1].
    - A: mean weight, [-1e5, 1e5] nA (negative for inhibitory pre).
    - U: Tsodyks-Markram utilisation mean, [0, 1]; D, F: its depression / facilitation time constants,
      [0, 1e5] ms (as the chapter-3 code used them).
    - delay: nominal transmission delays, [0, 10000] ms.
    - lam: the length constant lambda, (0, 1000] grid units (p = C exp(-(D/lam)^2)).
    - cutoff: pairs with p below it are skipped (0 disables), [0, 1].
    - weight_sd: SD of the weight as a fraction of A, [0, 10].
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
        ranges = {"C": (0.0, 1.0, ""), "A": (*WEIGHT_NA, "nA"), "U": (0.0, 1.0, ""), "D": (*STP_TIME_MS, "ms"),
                  "F": (*STP_TIME_MS, "ms"), "delay": (*DELAY_MS, "ms")}
        for tname, (lo, hi, unit) in ranges.items():
            table = getattr(self, tname)
            if not isinstance(table, dict):
                raise ValueError(f"{tname} must be a dict with the keys {CONNECTION_TYPES}, got {type(table).__name__}")
            if set(table) != set(CONNECTION_TYPES):
                raise ValueError(f"{tname} must have exactly the keys {CONNECTION_TYPES}, got {sorted(map(str, table))}")
            object.__setattr__(self, tname, {k: _check_range(f"{tname}[{k}]", table[k], lo, hi, unit=unit)
                                             for k in CONNECTION_TYPES})
        object.__setattr__(self, "lam", _check_range("lam", self.lam, 0.0, 1e3, lo_open=True))
        object.__setattr__(self, "cutoff", _check_range("cutoff", self.cutoff, 0.0, 1.0))
        object.__setattr__(self, "weight_sd", _check_range("weight_sd", self.weight_sd, 0.0, 10.0))

    def replace(self, **changes: Any) -> "ConnectionParams":
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)


def check_semantics(semantics: str) -> str:
    """Return ``semantics`` if it is one of :data:`SEMANTICS`, else raise ``ValueError``."""
    if not isinstance(semantics, str) or semantics not in SEMANTICS:
        raise ValueError(f"semantics={semantics!r} is not allowed; choose one of {SEMANTICS}")
    return semantics


def check_refractory(rule: str) -> str:
    """Return ``rule`` if it is one of :data:`REFRACTORY_RULES`, else raise ``ValueError``."""
    if not isinstance(rule, str) or rule not in REFRACTORY_RULES:
        raise ValueError(f"refractory={rule!r} is not allowed; choose one of {REFRACTORY_RULES}")
    return rule


def brian14_times(params: "LIFParams") -> tuple[float, float]:
    """(dt_s, gap) of the ``"brian1.4"`` refractoriness in seconds, computed as Brian 1.4 did: the clock's dt
    ``dt * ms`` and ``max_refractory - dt/2`` with max_refractory = max(tau_refrac_E, tau_refrac_I) * ms."""
    dt_s = float(params.dt) * 0.001
    return dt_s, max(float(params.tau_refrac_E), float(params.tau_refrac_I)) * 0.001 - 0.5 * dt_s


def check_delay_rule(rule: str) -> str:
    """Return ``rule`` if it is one of :data:`DELAY_RULES`, else raise ``ValueError``."""
    if not isinstance(rule, str) or rule not in DELAY_RULES:
        raise ValueError(f"delay_rule={rule!r} is not allowed; choose one of {DELAY_RULES}")
    return rule


def check_bool(name: str, value: Any) -> bool:
    """``value`` as a bool when it is one (Python or numpy), else ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return bool(value)
    raise ValueError(f"{name} must be True or False, got {value!r}")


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
