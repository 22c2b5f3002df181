"""The host side of a closed-loop trial, and the generic host path that runs any plant on any backend.

:class:`HostLoop` is the protocol's closed-loop arithmetic (:mod:`lsmarm.backends.protocol`): the
input map (by default the fed-back outputs, normalised) encoded on the code's grid, the readouts
applied to the filtered states (their dot products summed as the native kernel's closed loops sum them,
so that a host loop and the kernel's fast paths give the same bits), de-normalisation, the combination of outputs by mode, and the
plant's step. The Brian2 backend calls it from a network operation once per step, the SpiNNaker
emulator once per tick (as a host would from live spikes), and :func:`run_stepwise` drives any
backend's ``reset`` / ``step`` / ``read_filter`` with it -- how a new plant is first written and how
a backend's fast path (the native kernel's C++ Baxter loop) is cross-validated.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .. import _kernel
from ..liquid import LiquidSpec
from .protocol import ClosedLoopResult, ClosedLoopTask, FeedbackMap, NonFiniteError, TrialSetup


def _dots(x: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """coef @ x summed as the kernel's closed loops sum a readout (``_kernel.lsm_readout_dots``: fixed partial
    sums, the same bits on every instruction set), so that a host loop and the kernel's fast paths agree bit
    for bit."""
    return _kernel.lsm_readout_dots(np.asarray(x, dtype=np.float64), coef)


class HostLoop:
    """The closed-loop arithmetic of the protocol (input map, readouts, de-normalisation, mode, plant).

    Every step's outputs, command and plant state are checked: a NaN or infinity stops the trial with
    :class:`~lsmarm.backends.protocol.NonFiniteError` naming ``trial`` (e.g. ``setups[3] (seed 7)``), the
    value and the step."""

    def __init__(self, specs: Sequence[LiquidSpec], task: ClosedLoopTask, trial: str = "the trial"):
        checked = task.check(specs)
        self.task = task
        self.trial = trial
        self.L = L = len(list(specs))
        self.J = J = checked.bias.shape[0]
        self.bias, self.span, self.alive = checked.bias, checked.span, checked.alive
        self.readouts = checked.readouts
        self.n_out_rows = 1 if task.mode == "monolithic" else L
        self._grid = task.code.grid_table()
        self._group_base = np.arange(task.code.n_groups) * task.code.group_size
        self.command = np.zeros((checked.steps + 1, J))
        self.command[0] = checked.start
        self.feedback = np.tile(checked.start, (L, 1))
        self.plant = task.plant
        self.input_map = task.input_map
        self.states = None
        if self.plant is not None:
            s0 = np.asarray(self.plant.reset(), dtype=np.float64).reshape(-1)
            self.states = np.zeros((checked.steps + 1, s0.shape[0]))
            self.states[0] = s0
            self.state = s0
        else:
            self.state = checked.start.copy()
        if self.input_map is not None:
            self.input_map.reset(self.state)
        self._default_map = FeedbackMap(self.bias, self.span)

    def values(self, k: int) -> np.ndarray:
        """(L, G) values each liquid's input groups encode at step k."""
        if self.input_map is None:
            return self._default_map.values(k, self.state, self.feedback)
        return np.stack([np.asarray(self.input_map.values(k, self.state, fb), dtype=np.float64).reshape(-1)
                         for fb in self.feedback])

    def active(self, k: int = 0) -> np.ndarray:
        """(L, G) active input indices of step k: the nearest grid point of every value (first on ties,
        NaN silent; the arithmetic of :meth:`PopulationCode.indices`), vectorised over the liquids."""
        norm = self.values(k)
        local = np.abs(self._grid[None, :, :] - np.nan_to_num(norm)[:, :, None]).argmin(axis=2)
        return np.where(np.isnan(norm), -1, local + self._group_base)

    def step(self, k: int, states: list) -> np.ndarray:
        """Outputs of step k from the filtered states; sets command[k + 1], the next feedback and the
        plant's state."""
        mode = self.task.mode
        if mode == "monolithic":
            x = np.concatenate([s if a else np.zeros_like(s) for s, a in zip(states, self.alive)])
            coef, icpt = self.readouts[0]
            out = self.bias + (_dots(x, coef) + icpt) * self.span
            outs = out[None, :]
            cmd = out
            self.feedback = np.tile(out, (self.L, 1))
        else:
            outs = np.stack([self.bias + (_dots(s, c) + b) * self.span for (c, b), s in zip(self.readouts, states)])
            cmd = outs[self.alive].mean(axis=0)
            if mode in ("parallel", "modular"):
                self.feedback = np.tile(cmd, (self.L, 1))
            else:  # single, serial: each liquid fed its own previous output
                self.feedback = outs.copy()
        if not np.isfinite(outs).all():
            self._nonfinite(k, "output", outs)
        if not np.isfinite(cmd).all():
            self._nonfinite(k, "command", cmd)
        self.command[k + 1] = cmd
        if self.plant is not None:
            self.state = np.asarray(self.plant.step(k, cmd), dtype=np.float64).reshape(-1)
            self.states[k + 1] = self.state
            if not np.all(np.isfinite(self.state)):
                self._nonfinite(k, "state", self.state)
        else:
            self.state = cmd
        return outs

    def _nonfinite(self, k: int, quantity: str, values: np.ndarray) -> None:
        """Raise NonFiniteError for the first non-finite entry of ``values`` (outputs (rows, J), the
        command (J,) or the plant's state (S,)) at step k."""
        arr = np.asarray(values, dtype=np.float64)
        j = int(np.flatnonzero(~np.isfinite(arr.reshape(-1)))[0])
        liquid, i = divmod(j, arr.shape[-1]) if arr.ndim == 2 and arr.shape[0] > 1 else (None, j % arr.shape[-1])
        raise NonFiniteError(self.trial, k, quantity, i, float(arr.reshape(-1)[j]), liquid)


def run_stepwise(backend_cls, specs: Sequence[LiquidSpec], task: ClosedLoopTask, setups: Sequence[TrialSetup],
                 record_outputs: bool = False, record_spikes: bool = False, trial_name: str = "the trial",
                 **options) -> ClosedLoopResult:
    """One closed-loop trial of any task (any plant, any input map) on any backend, step by step: one
    backend object per liquid, ``reset`` from its setup, then per step ``step`` and ``read_filter``
    of every liquid and :meth:`HostLoop.step` (``trial_name`` names the trial in a
    :class:`~lsmarm.backends.protocol.NonFiniteError`)."""
    specs = list(specs)
    setups = list(setups)
    if len(setups) != len(specs):
        raise ValueError(f"setups must hold one TrialSetup per liquid ({len(specs)}), got {len(setups)}")
    loop = HostLoop(specs, task, trial_name)
    sims = [backend_cls(s, task.code, **options) for s in specs]
    for sim, st in zip(sims, setups):
        sim.reset(st)
    steps = int(task.steps)
    outputs = np.zeros((steps, loop.n_out_rows, loop.J)) if record_outputs else None
    rasters = [np.zeros((steps, s.n), dtype=bool) for s in specs] if record_spikes else None
    for k in range(steps):
        act = loop.active(k)
        states = []
        for li, sim in enumerate(sims):
            try:
                spk = sim.step(act[li])
            except NonFiniteError as e:
                raise e.renamed(trial_name, li) from None
            if rasters is not None:
                rasters[li][k] = spk
            states.append(sim.read_filter())
        outs = loop.step(k, states)
        if outputs is not None:
            outputs[k] = outs
    return ClosedLoopResult(command=loop.command, outputs=outputs, spikes=rasters, state=loop.states)
