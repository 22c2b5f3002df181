"""The backend protocol: one network description, many simulators.

Every simulator of a :class:`~lsmarm.liquid.LiquidSpec` (``native``, ``brian2``, ``spinnaker``)
implements :class:`Backend`. Chapters only talk to this protocol (via :func:`lsmarm.backends.get`),
never to a backend's internals. The step semantics each backend follows are written once, in
:mod:`lsmarm.params`.

Trial randomness is part of the protocol so that every backend gives the same trial for the same
seed: the per-trial constants (initial v, and i_offset / v_reset where the spec does not fix them)
come from :func:`lsmarm.liquid.trial_constants` with ``numpy.random.default_rng(seed)``, unless
given; the noise current is either the backend's own generator seeded by ``seed`` or a supplied
(steps, N) array in nA (row k used during step k; past its end the last row repeats).

Inputs are the population codes of :mod:`lsmarm.encoding`: per step, one global input index per
group (-1 = silent); the backend adds the code's projection weights of the active inputs to ``ie``.

Closed loop (chapters 4-7; FACTS section 3) for an ensemble of liquids, each with a readout, in
``mode``:
- ``single``: one liquid fed its own previous output.
- ``parallel`` / ``modular``: every liquid is fed the mean of all outputs of the previous step.
- ``serial``: each liquid is fed its own previous output (copies of one liquid, differing in noise
  and initial v).
- ``monolithic``: every liquid is fed the previous output of one readout over the concatenated
  filtered states (liquid order).
Step k (k = 0 .. steps-1): encode the fed-back joints ``(feedback - bias)/range`` on the code's grid,
step every liquid, feed this step's spikes to the membrane filter and read it at ``t = k dt``,
output = ``bias + (state . coef + intercept) * range``, combine. The commanded trajectory is
``[start, command_0, ..., command_{steps-1}]``, shape (steps + 1, J).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..encoding import PopulationCode
from ..liquid import Damage, LiquidSpec, TrialConstants

MODES = ("single", "parallel", "serial", "modular", "monolithic")


def check_mode(mode: str) -> str:
    """Return ``mode`` if it is one of :data:`MODES`, else raise ``ValueError``."""
    if mode not in MODES:
        raise ValueError(f"mode={mode!r} is not allowed; choose one of {MODES}")
    return mode


@dataclass
class TrialResult:
    """One open-loop trial: spikes (T, N) bool; filtered (T, N) read after each step (or None);
    v (T, N) membrane trace in mV when recorded (or None)."""

    spikes: np.ndarray
    filtered: np.ndarray | None = None
    v: np.ndarray | None = None


@dataclass
class TrialSetup:
    """How one liquid starts a trial: seed, noise sigma (nA; None = the spec's ``i_noise``),
    optional shared noise (steps, N) nA, optional constants and damage.

    reset_draws: optional (steps, N) reset voltages (mV) for the ``exact`` semantics with a reset
    redrawn at every spike: a neuron spiking in step k resets to ``reset_draws[k, i]`` (past the
    end the last row repeats); None = the backend's own generator draws them."""

    seed: int
    noise_sigma: float | None = None
    noise: np.ndarray | None = None
    constants: TrialConstants | None = None
    damage: Damage | None = None
    reset_draws: np.ndarray | None = None


@dataclass
class ClosedLoopTask:
    """What a closed-loop trial needs besides the liquids.

    code: the input population code. readouts: per liquid, (coef (J, N), intercept (J,)) -- for
    ``monolithic`` one (coef (J, sum N), intercept). bias, range_: (J,) de-normalisation (rad).
    start: (J,) start joints (rad). steps: number of steps. mode: one of :data:`MODES`.
    column_alive: (L,) bool, whole liquids disconnected (chapter 7): a dead liquid's output is left
    out of the mean (modular) or its block of the state is zero (monolithic).
    """

    code: PopulationCode
    readouts: Sequence[tuple]
    bias: np.ndarray
    range_: np.ndarray
    start: np.ndarray
    steps: int
    mode: str = "parallel"
    column_alive: np.ndarray | None = None

    def __post_init__(self) -> None:
        check_mode(self.mode)
        if int(self.steps) < 1:
            raise ValueError(f"steps={self.steps} is out of range; allowed [1, inf)")


@dataclass
class ClosedLoopResult:
    """command: (steps + 1, J) commanded joints (rad); outputs: (steps, L, J) per-liquid outputs
    when asked (or None); spikes: per liquid (steps, N) rasters when asked (or None)."""

    command: np.ndarray
    outputs: np.ndarray | None = None
    spikes: list | None = field(default=None)


class Backend(abc.ABC):
    """A simulator of one :class:`LiquidSpec` with an input code.

    Subclasses implement ``reset``, ``step`` and ``run``; ensemble-level calls
    (:meth:`closed_loop`, :meth:`batch_open_loop`) are class methods so that a backend can run all
    liquids of a trial in one native call.
    """

    name: str = "abstract"

    def __init__(self, spec: LiquidSpec, code: PopulationCode | None = None, **options):
        self.spec = spec
        self.code = code
        self.options = options
        self._ready = False  # set by reset: step and run need a trial started

    def _check_ready(self) -> None:
        if not self._ready:
            raise ValueError("call reset(setup) before step/run")

    @abc.abstractmethod
    def reset(self, setup: TrialSetup) -> None:
        """Start a trial: constants, state, noise source and damage from ``setup``."""

    @abc.abstractmethod
    def step(self, active: np.ndarray) -> np.ndarray:
        """Advance one step with the (G,) active input indices (-1 = silent); return (N,) bool spikes."""

    @abc.abstractmethod
    def run(self, active: np.ndarray, record_v: bool = False, filtered: bool = True) -> TrialResult:
        """A whole open-loop trial of (T, G) active inputs from the current reset state."""

    @classmethod
    @abc.abstractmethod
    def closed_loop(cls, specs: Sequence[LiquidSpec], task: ClosedLoopTask, setups: Sequence[TrialSetup],
                    record_outputs: bool = False, record_spikes: bool = False, **options) -> ClosedLoopResult:
        """One closed-loop trial of an ensemble (see the module docstring)."""


def check_ensemble(specs: Sequence[LiquidSpec], task: ClosedLoopTask) -> list:
    """The checks every backend's closed loop starts with: ``task`` is a :class:`ClosedLoopTask` with
    a known mode, there is at least one liquid, and ``single`` has exactly one. Returns the specs as a list."""
    if not isinstance(task, ClosedLoopTask):
        raise ValueError(f"task must be a ClosedLoopTask, got {type(task).__name__}")
    check_mode(task.mode)
    specs = list(specs)
    if len(specs) < 1:
        raise ValueError("specs must hold at least one LiquidSpec")
    if task.mode == "single" and len(specs) != 1:
        raise ValueError(f"mode='single' needs exactly one liquid, got {len(specs)}")
    return specs
