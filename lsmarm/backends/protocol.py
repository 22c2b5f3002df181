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

Closed loop = liquids + readouts + an input map + a plant (:class:`ClosedLoopTask`). Step k
(k = 0 .. steps-1): the input map says what each input group encodes (from the plant's state and the
fed-back output); every liquid steps; its membrane filter is fed this step's spikes and read at
``t = k dt``; the readouts give outputs ``bias + (state . coef + intercept) * range``, combined by
``mode`` into this step's command; the plant steps with the command (``plant.step(k, command)``).
Without a plant and an input map the task is the Baxter joint-position loop of chapters 4-7 (thesis
sections 5.2.1 and 5.2.4): the plant's state is the command and the input encodes the fed-back joints
``(feedback - bias) / range`` -- the loop the native kernel runs in C++; any other plant runs on
every backend through the host path (:mod:`lsmarm.backends.hostloop`).

Modes, for an ensemble of liquids each with a readout:
- ``single``: one liquid fed its own previous output.
- ``parallel`` / ``modular``: every liquid is fed the mean of all outputs of the previous step.
- ``serial``: each liquid is fed its own previous output (copies of one liquid, differing in noise
  and initial v).
- ``monolithic``: every liquid is fed the previous output of one readout over the concatenated
  filtered states (liquid order).
The commanded trajectory is ``[start, command_0, ..., command_{steps-1}]``, shape (steps + 1, J);
with a plant, its states ``[reset(), step(0, command_0), ...]`` shape (steps + 1, S).
"""

from __future__ import annotations

import abc
import math
import numbers
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..encoding import PopulationCode
from ..liquid import Damage, LiquidSpec, TrialConstants
from ..params import CURRENT_NA, NOISE_NA, NOISE_SIGMA_NA, VOLTAGE_MV
from ..readout import READOUT_MAX, SCALE_MAX

MODES = ("single", "parallel", "serial", "modular", "monolithic")
SEED_MAX = 2 ** 64 - 1
# a closed loop's readouts (|coef|, |intercept|) and its bias, range_ and start (rad for joints, any plant's
# own units) are bounded like a LinearReadout's (lsmarm.readout)


class NonFiniteError(ValueError, FloatingPointError):
    """A trial's state (v, ie, ii), output, command or plant state became NaN or infinite, and the trial
    was stopped. Attributes: ``trial`` (its name, e.g. ``setups[3] (seed 7)``), ``liquid`` (or None),
    ``step`` (the first step with a non-finite value, 0-based), ``quantity`` ('v', 'ie', 'ii', 'output',
    'command', 'state'), ``index`` (neuron or output), ``value``; the message is ``"<trial>[, liquid l]:
    <detail>"``."""

    _WHAT = {"v": "the membrane voltage", "ie": "the excitatory synaptic current",
             "ii": "the inhibitory synaptic current", "output": "the readout output", "command": "the command",
             "state": "the plant's state"}

    def __init__(self, trial: str, step: int, quantity: str, index: int, value: float, liquid: int | None = None):
        self.trial, self.step, self.quantity, self.index, self.value, self.liquid = (trial, step, quantity, index,
                                                                                     value, liquid)
        self.detail = (f"{self._WHAT.get(quantity, quantity)} {quantity}[{index}] became {value} at step {step}, "
                       "the trial's first non-finite value; the trial was stopped")
        where = trial if liquid is None else f"{trial}, liquid {liquid}"
        super().__init__(f"{where}: {self.detail}")

    def renamed(self, trial: str, liquid: int | None = None) -> "NonFiniteError":
        """The same finding named by the caller's trial (and liquid)."""
        return NonFiniteError(trial, self.step, self.quantity, self.index, self.value,
                              self.liquid if liquid is None else liquid)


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
    """How one liquid starts a trial: seed (an integer in [0, 2**64 - 1]), noise sigma (a real number in
    [0, 1000] nA; None = the spec's ``i_noise``), optional shared noise (steps, N) real values in
    [-1e5, 1e5] nA, optional constants (:class:`~lsmarm.liquid.TrialConstants`: v_init in [-1000, 1000] mV,
    i_offset in [-1000, 1000] nA, v_reset in [-1000, v_thresh] mV) and damage.

    reset_draws: optional (steps, N) reset voltages in [-1000, 1000] mV for the ``exact`` semantics with a
    reset redrawn at every spike: a neuron spiking in step k resets to ``reset_draws[k, i]`` (past the
    end the last row repeats); None = the backend's own generator draws them. Every backend's reset checks
    these (:func:`check_setup`: a ValueError names the field and the range)."""

    seed: int
    noise_sigma: float | None = None
    noise: np.ndarray | None = None
    constants: TrialConstants | None = None
    damage: Damage | None = None
    reset_draws: np.ndarray | None = None


def check_seed(seed) -> int:
    """``seed`` as an int in [0, 2**64 - 1], else ``ValueError``."""
    if type(seed) is int and 0 <= seed <= SEED_MAX:
        return seed
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    s = int(seed)
    if not 0 <= s <= SEED_MAX:
        raise ValueError(f"seed={s} is out of range; allowed [0, 2**64 - 1]")
    return s


def _in_range(arr: np.ndarray, name: str, lo: float, hi: float, unit: str) -> None:
    """``ValueError`` naming ``name`` unless every value is finite and in [lo, hi] (one min and one max)."""
    if arr.size == 0 or (arr.min() >= lo and arr.max() <= hi):
        return
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or infinity")
    worst = float(arr.max() if arr.max() > hi else arr.min())
    u = f" {unit}" if unit else ""
    raise ValueError(f"{name} contains {worst:g}, out of range; allowed [{lo:g}, {hi:g}]{u}")


def _real_rows(a, n: int, name: str, lo: float, hi: float, unit: str) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype == bool or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name} must be a real float array, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != n or arr.shape[0] < 1:
        raise ValueError(f"{name} must be shaped (steps >= 1, {n}), got {arr.shape}")
    _in_range(arr, name, lo, hi, unit)
    return arr


def real_vector(a, n: int, name: str) -> np.ndarray:
    """``a`` as a C-contiguous float64 (n,) array of finite values, else ``ValueError`` naming ``name``."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n,) and a.flags.c_contiguous:
        # the common case, checked without dtype inspection (per-trial call overhead)
        if not np.isfinite(a).all():
            raise ValueError(f"{name} contains NaN or infinity")
        return a
    arr = np.asarray(a)
    if arr.dtype == bool or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name} must be a real float array, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if arr.shape != (n,):
        raise ValueError(f"{name} must be shaped ({n},), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or infinity")
    return arr


@dataclass(frozen=True)
class CheckedSetup:
    """A :class:`TrialSetup` checked against its spec (:func:`check_setup`): seed int, sigma float nA,
    noise / reset_draws float64 (steps, N) or None, constants and damage checked or None."""

    seed: int
    sigma: float
    noise: np.ndarray | None
    reset_draws: np.ndarray | None
    constants: TrialConstants | None
    damage: Damage | None


def check_setup(setup, spec: LiquidSpec, name: str = "setup", reset_draws_used: bool | None = None) -> CheckedSetup:
    """The one check of a :class:`TrialSetup` against ``spec`` that every backend's reset starts with;
    errors name the field (``name.noise``, ...) and the allowed values. ``reset_draws_used``: whether
    the backend's semantics uses reset draws (False refuses supplied ones; None does not check).

    Ranges (:mod:`lsmarm.params`): noise_sigma [0, 1000] nA; noise values [-1e5, 1e5] nA; reset_draws and
    constants.v_init [-1000, 1000] mV; constants.i_offset [-1000, 1000] nA; constants.v_reset
    [-1000, spec.params.v_thresh] mV; everything finite."""
    if not isinstance(setup, TrialSetup):
        raise ValueError(f"{name} must be a TrialSetup, got {type(setup).__name__}")
    seed = check_seed(setup.seed)
    n = spec.n
    sigma = spec.params.i_noise if setup.noise_sigma is None else setup.noise_sigma
    if type(sigma) is not float:
        if isinstance(sigma, (bool, np.bool_)) or not isinstance(sigma, numbers.Real):
            raise ValueError(f"{name}.noise_sigma must be a real number, got {setup.noise_sigma!r}")
        try:
            sigma = float(sigma)
        except OverflowError:
            sigma = math.inf
        except (TypeError, ValueError):
            raise ValueError(f"{name}.noise_sigma must be a real number, got {setup.noise_sigma!r}") from None
    if not (NOISE_SIGMA_NA[0] <= sigma <= NOISE_SIGMA_NA[1]):
        raise ValueError(f"{name}.noise_sigma={sigma} is out of range; allowed [{NOISE_SIGMA_NA[0]:g}, "
                         f"{NOISE_SIGMA_NA[1]:g}] nA")
    noise = None if setup.noise is None else _real_rows(setup.noise, n, f"{name}.noise", *NOISE_NA, "nA")
    resets = (None if setup.reset_draws is None
              else _real_rows(setup.reset_draws, n, f"{name}.reset_draws", *VOLTAGE_MV, "mV"))
    if resets is not None and reset_draws_used is False:
        raise ValueError(f"{name}.reset_draws are only used by the 'exact' semantics with v_reset_per_spike")
    c = setup.constants
    if c is not None:
        if not isinstance(c, TrialConstants):
            raise ValueError(f"{name}.constants must be TrialConstants, got {type(c).__name__}")
        limits = {"v_init": (*VOLTAGE_MV, "mV"), "i_offset": (*CURRENT_NA, "nA"),
                  "v_reset": (VOLTAGE_MV[0], spec.params.v_thresh, "mV")}
        for k, (lo, hi, unit) in limits.items():
            a = np.asarray(getattr(c, k))
            if a.dtype == bool or not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
                raise ValueError(f"{name}.constants.{k} must be a real float array, got dtype {a.dtype}")
            if a.shape != (n,):
                raise ValueError(f"{name}.constants.{k} must be shaped ({n},), got {a.shape}")
            _in_range(a, f"{name}.constants.{k}", lo, hi, unit)
    d = setup.damage
    if d is not None:
        if not isinstance(d, Damage):
            raise ValueError(f"{name}.damage must be a Damage, got {type(d).__name__}")
        for k, size in (("synapse_alive", spec.n_synapses), ("neuron_alive", n)):
            m = getattr(d, k)
            if m is None:
                continue
            m = np.asarray(m)
            if m.dtype != bool:
                raise ValueError(f"{name}.damage.{k} must be a bool array, got dtype {m.dtype}")
            if m.shape != (size,):
                raise ValueError(f"{name}.damage.{k} must be shaped ({size},), got {m.shape}")
    return CheckedSetup(seed, sigma, noise, resets, c, d)


# --------------------------------------------------------------------------------------------------
# closed loops: plants and input maps


class Plant(abc.ABC):
    """What a closed loop's commands drive (in the spirit of Nengo's ``Process.make_step``).

    ``reset()`` starts a trial and returns the (S,) state; ``step(k, command)`` applies step k's (J,)
    command and returns the state after it. A plant is stateful: every trial resets it."""

    @abc.abstractmethod
    def reset(self) -> np.ndarray:
        """Start a trial; the (S,) initial state."""

    @abc.abstractmethod
    def step(self, k: int, command: np.ndarray) -> np.ndarray:
        """Apply step k's command; the (S,) state after it."""


class JointPositionPlant(Plant):
    """The Baxter loop's plant: joints that go where they are commanded (state = command)."""

    def __init__(self, start):
        self.start = np.asarray(start, dtype=np.float64).copy()

    def reset(self) -> np.ndarray:
        return self.start.copy()

    def step(self, k: int, command: np.ndarray) -> np.ndarray:
        return np.array(command, dtype=np.float64)


class InputMap(abc.ABC):
    """What each input group encodes at step k: ``values(k, state, feedback)`` -> (G,) values on the
    code's grid (its own units; NaN = the group is silent), from the plant's state after step k - 1
    and the liquid's fed-back output (the command of step k - 1 in modes that share it, ``start``
    at k = 0). ``reset(state)`` starts a trial (e.g. clears a delay line)."""

    def reset(self, state: np.ndarray) -> None:
        """Start a trial from the plant's initial state; nothing by default."""

    @abc.abstractmethod
    def values(self, k: int, state: np.ndarray, feedback: np.ndarray) -> np.ndarray:
        """(G,) values to encode at step k."""


class FeedbackMap(InputMap):
    """The Baxter loop's input map: the fed-back output, normalised, ``(feedback - bias) / range``."""

    def __init__(self, bias, range_):
        self.bias = np.asarray(bias, dtype=np.float64)
        self.span = np.asarray(range_, dtype=np.float64)

    def values(self, k: int, state: np.ndarray, feedback: np.ndarray) -> np.ndarray:
        return (feedback - self.bias) / self.span


@dataclass(frozen=True)
class CheckedTask:
    """A :class:`ClosedLoopTask` checked against its liquids (:meth:`ClosedLoopTask.check`): bias,
    span, start (J,) float64, alive (L,) bool, readouts as float64 (coef, intercept) pairs."""

    bias: np.ndarray
    span: np.ndarray
    start: np.ndarray
    alive: np.ndarray
    readouts: list
    steps: int


@dataclass
class ClosedLoopTask:
    """What a closed-loop trial needs besides the liquids.

    code: the input population code. readouts: per liquid, (coef (J, N), intercept (J,)) -- for
    ``monolithic`` one (coef (J, sum N), intercept). bias, range_: (J,) de-normalisation of the
    outputs (rad for joints). start: (J,) the output fed back before the first step (start joints,
    or e.g. zero torque). steps: number of steps. mode: one of :data:`MODES`.
    column_alive: (L,) bool, whole liquids disconnected (chapter 7): a dead liquid's output is left
    out of the mean (modular) or its block of the state is zero (monolithic).
    plant: a :class:`Plant` (None = joint positions, the state is the command). input_map: an
    :class:`InputMap` (None = :class:`FeedbackMap` of bias and range_).
    """

    code: PopulationCode
    readouts: Sequence[tuple]
    bias: np.ndarray
    range_: np.ndarray
    start: np.ndarray
    steps: int
    mode: str = "parallel"
    column_alive: np.ndarray | None = None
    plant: Plant | None = None
    input_map: InputMap | None = None

    def __post_init__(self) -> None:
        check_mode(self.mode)
        if isinstance(self.steps, (bool, np.bool_)) or not isinstance(self.steps, (int, np.integer)) or int(self.steps) < 1:
            raise ValueError(f"steps={self.steps!r} is out of range; allowed integers in [1, inf)")
        if self.plant is not None and not isinstance(self.plant, Plant):
            raise ValueError(f"plant must be a Plant, got {type(self.plant).__name__}")
        if self.input_map is not None and not isinstance(self.input_map, InputMap):
            raise ValueError(f"input_map must be an InputMap, got {type(self.input_map).__name__}")

    @property
    def joint_position(self) -> bool:
        """True for the Baxter loop (no plant or a :class:`JointPositionPlant`, the default input map):
        the loop a backend may run on a fast path of its own."""
        return isinstance(self.plant, (type(None), JointPositionPlant)) and self.input_map is None

    def check(self, specs: Sequence[LiquidSpec]) -> CheckedTask:
        """The one check of the task against its liquids (every backend's closed loop starts with it)."""
        specs = check_ensemble(specs, self)
        L = len(specs)
        if not isinstance(self.code, PopulationCode):
            raise ValueError(f"task.code must be a PopulationCode, got {type(self.code).__name__}")
        J = len(np.atleast_1d(np.asarray(self.bias)))
        bias, span, start = (real_vector(getattr(self, k), J, f"task.{k}") for k in ("bias", "range_", "start"))
        if not np.abs(np.concatenate((bias, span, start))).max(initial=0.0) <= SCALE_MAX:  # (finite: real_vector)
            for k, v in (("bias", bias), ("range_", span), ("start", start)):
                _in_range(v, f"task.{k}", -SCALE_MAX, SCALE_MAX, "(the outputs' units)")
        if (span == 0).any():
            raise ValueError(f"task.range_ must be non-zero for every output, got {span}")
        if self.input_map is None and self.code.n_groups != J:
            raise ValueError(f"the code has {self.code.n_groups} groups, the task {J} outputs (the default input "
                             "map encodes each fed-back output in its own group)")
        if self.column_alive is None:
            alive = np.ones(L, dtype=bool)
        else:
            alive = np.asarray(self.column_alive)
            if alive.dtype != bool or alive.shape != (L,):
                raise ValueError(f"task.column_alive must be ({L},) bool, got {alive.dtype} {alive.shape}")
            alive = np.ascontiguousarray(alive)
        if not alive.any():
            raise ValueError("task.column_alive must keep at least one liquid")
        ro = list(self.readouts)
        ns = [s.n for s in specs]
        if self.mode == "monolithic":
            if len(ro) != 1:
                raise ValueError(f"mode='monolithic' needs one readout over the concatenated states, got {len(ro)}")
            shapes = [(J, sum(ns))]
        else:
            if len(ro) != L:
                raise ValueError(f"mode={self.mode!r} needs one readout per liquid ({L}), got {len(ro)}")
            shapes = [(J, n) for n in ns]
        readouts = []
        for r, ((coef, icpt), shp) in enumerate(zip(ro, shapes)):
            # memory order kept: numpy's matrix-vector product sums in an order that depends on it
            for part, a in (("coef", coef), ("intercept", icpt)):
                if not (type(a) is np.ndarray and a.dtype == np.float64) and np.asarray(a).dtype.kind not in "iuf":
                    raise ValueError(f"task.readouts[{r}] {part} must be a real array, got dtype {np.asarray(a).dtype}")
            coef = np.asarray(coef, dtype=np.float64)
            icpt = np.asarray(icpt, dtype=np.float64)
            if coef.shape != shp or icpt.shape != (J,):
                raise ValueError(f"task.readouts[{r}] must be (coef {shp}, intercept ({J},)), "
                                 f"got ({coef.shape}, {icpt.shape})")
            # finite and within READOUT_MAX (a NaN fails the comparisons of _in_range)
            _in_range(coef, f"task.readouts[{r}] coef", -READOUT_MAX, READOUT_MAX, "(per unit of filtered state)")
            _in_range(icpt, f"task.readouts[{r}] intercept", -READOUT_MAX, READOUT_MAX, "")
            readouts.append((coef, icpt))
        return CheckedTask(bias, span, start, alive, readouts, int(self.steps))


@dataclass
class ClosedLoopResult:
    """command: (steps + 1, J) commands (rad for joints); outputs: (steps, L, J) per-liquid outputs
    when asked (or None); spikes: per liquid (steps, N) rasters when asked (or None); state:
    (steps + 1, S) plant states when the task has a plant (or None); extras: what a backend adds
    (the emulator: ``counters`` per liquid, ``inputs`` (steps, L, G) when asked)."""

    command: np.ndarray
    outputs: np.ndarray | None = None
    spikes: list | None = field(default=None)
    state: np.ndarray | None = None
    extras: dict = field(default_factory=dict)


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
    def read_filter(self) -> np.ndarray:
        """(N,) membrane-filter read after the last step (zeros before the first): what a readout of a
        step-wise closed loop reads."""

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
