"""The host side of a closed-loop trial, shared by the backends that run it in Python.

:class:`HostLoop` is the protocol's closed-loop arithmetic (:mod:`lsmarm.backends.protocol`):
encoding the fed-back joints, applying the readouts to the filtered states, de-normalising and
combining the outputs by mode. The Brian2 backend calls it from a network operation once per step,
the SpiNNaker emulator once per tick (as a host would from live spikes); the native kernel does the
same arithmetic in C++.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..liquid import LiquidSpec
from .protocol import ClosedLoopTask


class HostLoop:
    """The closed-loop arithmetic of the protocol (mode, readouts, de-normalisation, encoding)."""

    def __init__(self, specs: Sequence[LiquidSpec], task: ClosedLoopTask):
        self.task = task
        self.L = L = len(specs)
        bias = np.asarray(task.bias, dtype=np.float64)
        rng_ = np.asarray(task.range_, dtype=np.float64)
        start = np.asarray(task.start, dtype=np.float64)
        self.J = J = bias.shape[0]
        if rng_.shape != (J,) or start.shape != (J,):
            raise ValueError(f"bias, range_ and start must all be shaped ({J},), got {rng_.shape}, {start.shape}")
        if np.any(rng_ == 0):
            raise ValueError(f"range_ must be non-zero for every joint, got {rng_}")
        if task.code.n_groups != J:
            raise ValueError(f"the code has {task.code.n_groups} groups, the task {J} joints")
        self.bias, self.rng_ = bias, rng_
        alive = np.ones(L, dtype=bool) if task.column_alive is None else np.asarray(task.column_alive, dtype=bool)
        if alive.shape != (L,) or not alive.any():
            raise ValueError(f"column_alive must be (L,) = ({L},) bool with at least one True, got {alive}")
        self.alive = alive
        ro = list(task.readouts)
        ns = [s.n for s in specs]
        if task.mode == "monolithic":
            if len(ro) != 1:
                raise ValueError(f"mode='monolithic' needs one readout, got {len(ro)}")
            coef, icpt = (np.asarray(x, dtype=np.float64) for x in ro[0])
            if coef.shape != (J, sum(ns)) or icpt.shape != (J,):
                raise ValueError(f"the monolithic readout must be (({J}, {sum(ns)}), ({J},)), "
                                 f"got ({coef.shape}, {icpt.shape})")
            self.readouts = [(coef, icpt)]
        else:
            if len(ro) != L:
                raise ValueError(f"mode={task.mode!r} needs one readout per liquid ({L}), got {len(ro)}")
            self.readouts = []
            for li, (coef, icpt) in enumerate(ro):
                coef, icpt = np.asarray(coef, dtype=np.float64), np.asarray(icpt, dtype=np.float64)
                if coef.shape != (J, ns[li]) or icpt.shape != (J,):
                    raise ValueError(f"readouts[{li}] must be (({J}, {ns[li]}), ({J},)), got ({coef.shape}, {icpt.shape})")
                self.readouts.append((coef, icpt))
        self.n_out_rows = 1 if task.mode == "monolithic" else L
        self._grid = np.array([np.asarray(g, dtype=np.float64) for g in task.code.grids])
        self._group_base = np.arange(task.code.n_groups) * task.code.group_size
        self.command = np.zeros((int(task.steps) + 1, J))
        self.command[0] = start
        self.feedback = np.tile(start, (L, 1))

    def active(self) -> np.ndarray:
        """(L, G) active input indices encoding each liquid's feedback: the same arithmetic as
        :meth:`PopulationCode.indices` (argmin |grid - value|, first on ties, NaN silent), vectorised
        over the liquids."""
        norm = (self.feedback - self.bias) / self.rng_
        local = np.abs(self._grid[None, :, :] - np.nan_to_num(norm)[:, :, None]).argmin(axis=2)
        return np.where(np.isnan(norm), -1, local + self._group_base)

    def step(self, k: int, states: list) -> np.ndarray:
        """Outputs of step k from the filtered states; sets command[k + 1] and the next feedback."""
        mode = self.task.mode
        if mode == "monolithic":
            x = np.concatenate([s if a else np.zeros_like(s) for s, a in zip(states, self.alive)])
            coef, icpt = self.readouts[0]
            out = self.bias + (coef @ x + icpt) * self.rng_
            outs = out[None, :]
            cmd = out
            self.feedback = np.tile(out, (self.L, 1))
        else:
            outs = np.stack([self.bias + (c @ s + b) * self.rng_ for (c, b), s in zip(self.readouts, states)])
            cmd = outs[self.alive].mean(axis=0)
            if mode in ("parallel", "modular"):
                self.feedback = np.tile(cmd, (self.L, 1))
            else:  # single, serial: each liquid fed its own previous output
                self.feedback = outs.copy()
        self.command[k + 1] = cmd
        return outs
