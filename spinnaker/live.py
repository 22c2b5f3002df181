"""The host side of the closed loop on a SpiNNaker machine, behind one connection interface.

A :class:`Connection` is what the host talks to, one tick at a time:

- ``send(liquid, ids)``: inject the input neurons ``ids`` of liquid ``liquid``'s input population now;
- ``receive()``: wait for the next tick and return, per liquid, the (N,) bool spikes the host heard.

:class:`HostProcess` runs the closed loop on any connection: per tick k it encodes the fed-back
command on the input code (the inputs computed from the spikes of tick k - 1, :class:`~lsmarm.backends.
hostloop.HostLoop`'s arithmetic), sends them, receives tick k's spikes, filters them (membrane filter,
tau 30 ms), applies the readouts, de-normalises, combines by mode, and steps the robot (optional
``robot(k, command)``: our MuJoCo Baxter or the Baxter SDK; the command is the joint positions).

Two connections:

- :class:`EmulatedBoard`: the emulator standing in for the board (``spinnaker.emulator``: one
  :class:`~spinnaker.emulator.SpinnakerBackend` per liquid) with the link's latency (``latency`` d:
  what is sent before tick k's ``receive`` is injected at tick k + d; until the host's first packet
  arrives the injector repeats the start posture's input, as :mod:`spinnaker.emulator`'s
  ``host_latency``) and packet loss (``loss`` p: every input and output spike lost independently
  with probability p). With d = 0 and p = 0 the host process gives the emulator's own closed loop bit
  for bit (tests/test_spinnaker_live.py).
- ``SpynnakerConnection`` in the exported live script (:mod:`spinnaker.pynn_export`,
  ``pynn_live.py``): sPyNNaker 7.4.1's ``SpynnakerLiveSpikesConnection`` (EIEIO over UDP) to
  ``SpikeInjector`` populations and from the liquids' live output
  (``external_devices.activate_live_output_for``), in lock step with ``external_devices.run_sync(run,
  sync_time=dt)`` and ``continue_simulation()`` after every tick.

:func:`task_from_description` rebuilds the closed-loop task (input code, float64 readouts, bias, range,
start, mode) from an exported description, so the host needs the description folder only.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Callable, Protocol, Sequence

import numpy as np

from lsmarm.backends.hostloop import HostLoop
from lsmarm.backends.protocol import ClosedLoopTask, TrialSetup
from lsmarm.encoding import PopulationCode
from lsmarm.readout import FILTER_TAU_MS, MembraneFilter

from . import description as D


class Connection(Protocol):
    """The link between the host and the board (see the module docstring)."""

    n_liquids: int

    def send(self, liquid: int, ids: np.ndarray) -> None:
        ...

    def receive(self) -> list[np.ndarray]:
        ...


def task_from_description(desc: D.Description, steps: int) -> tuple[ClosedLoopTask, list[int]]:
    """The closed-loop task a description's readouts make (float64 copies), and each liquid's size."""
    man = desc.manifest
    if "input_code" not in man or "readout" not in man:
        raise ValueError("the description has no input code or no readouts: export it with both")
    ic, ro = man["input_code"], man["readout"]
    code = PopulationCode(grids=tuple(np.asarray(g, float) for g in desc.arrays["code.grids"]),
                          slice_size=int(ic["slice_size"]), amplitude=float(ic["amplitude_nA"]), sigma=float(ic["sigma"]),
                          center_scale=float(ic["center_scale"]), excitatory_only=bool(ic["excitatory_only"]),
                          names=tuple(ic["names"]))
    readouts = [(desc.arrays[f"readout{k}.coef_f64"], desc.arrays[f"readout{k}.intercept_f64"])
                for k in range(int(ro["n_readouts"]))]
    if ro.get("start_rad") is None:
        raise ValueError("the description records no start posture (export with start=...)")
    task = ClosedLoopTask(code=code, readouts=readouts, bias=desc.arrays["readout.bias_f64"],
                          range_=desc.arrays["readout.range_f64"], start=np.asarray(ro["start_rad"], float),
                          steps=int(steps), mode=ro["mode"])
    return task, [int(desc.population(p)["n"]) for p in desc.liquids()]


class HostProcess:
    """The host's closed loop on a :class:`Connection` (see the module docstring).

    task: the closed-loop task (code, readouts, bias, range, start, mode); sizes: each liquid's neuron
    count; dt: the time step (ms); robot: optional ``robot(k, command)`` called every tick."""

    def __init__(self, task: ClosedLoopTask, sizes: Sequence[int], dt: float = 2.0,
                 robot: Callable[[int, np.ndarray], None] | None = None):
        self.task = task
        self.sizes = [int(n) for n in sizes]
        self.dt = float(dt)
        self.robot = robot

    def run(self, connection: Connection, steps: int | None = None) -> dict:
        """Run ``steps`` ticks (default the task's); returns the command (steps + 1, J), the inputs sent
        (steps, L, G; -1 where a group sent nothing) and the spikes heard per liquid per tick."""
        steps = int(self.task.steps if steps is None else steps)
        if connection.n_liquids != len(self.sizes):
            raise ValueError(f"the connection has {connection.n_liquids} liquids, the task {len(self.sizes)}")
        loop = HostLoop([SimpleNamespace(n=n) for n in self.sizes], self.task, "the live trial")
        filters = [MembraneFilter(n, dt=self.dt, tau=FILTER_TAU_MS) for n in self.sizes]
        sent = np.zeros((steps, len(self.sizes), self.task.code.n_groups), dtype=np.int64)
        heard = np.zeros(steps, dtype=np.int64)
        for k in range(steps):
            act = loop.active(k)
            sent[k] = act
            for li in range(len(self.sizes)):
                connection.send(li, act[li][act[li] >= 0])
            spikes = connection.receive()
            heard[k] = int(sum(int(np.count_nonzero(s)) for s in spikes))
            loop.step(k, [f.update(np.asarray(s, bool)) for f, s in zip(filters, spikes)])
            if self.robot is not None:
                self.robot(k, loop.command[k + 1])
        return {"command": loop.command, "inputs": sent, "spikes_heard": heard}


class EmulatedBoard:
    """The emulator standing in for a board behind the :class:`Connection` interface.

    specs, code: the liquids and input code; setups: each liquid's :class:`TrialSetup`; latency: ticks
    between a send and its injection; loss: probability that a spike packet is lost (each input and
    each output spike, independently, from a generator seeded by the setups' seeds and ``loss_seed``);
    options: the emulator's (``noise``, ``noise_sources``, ...)."""

    def __init__(self, specs, code, setups: Sequence[TrialSetup], latency: int = 0, loss: float = 0.0,
                 loss_seed: int = 0, **options):
        from .emulator import MAX_LATENCY, SpinnakerBackend

        if isinstance(latency, bool) or not isinstance(latency, (int, np.integer)) or not 0 <= latency <= MAX_LATENCY:
            raise ValueError(f"latency={latency!r} is out of range; allowed integers in [0, {MAX_LATENCY}] ticks")
        if isinstance(loss, bool) or not isinstance(loss, (int, float, np.floating)) or not 0 <= loss < 1:
            raise ValueError(f"loss={loss!r} is out of range; allowed [0, 1)")
        if len(setups) != len(specs):
            raise ValueError(f"setups must have one TrialSetup per liquid ({len(specs)}), got {len(setups)}")
        self.n_liquids = len(specs)
        self.G = code.n_groups
        self.group_size = code.group_size
        self.sims = []
        for spec, st in zip(specs, setups):
            sim = SpinnakerBackend(spec, code, **options)
            sim.reset(st)
            self.sims.append(sim)
        self.latency, self.loss = int(latency), float(loss)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(st.seed) for st in setups] + [int(loss_seed)]))
        self._batch = [[] for _ in specs]
        self._queue: list = []
        self._first = None
        self.lost = np.zeros(2, dtype=np.int64)  # input spikes, output spikes
        self.tick = 0

    def send(self, liquid: int, ids: np.ndarray) -> None:
        """Queue input spikes for the next tick (+ latency)."""
        if not 0 <= int(liquid) < self.n_liquids:
            raise ValueError(f"liquid={liquid} is out of range; allowed [0, {self.n_liquids - 1}]")
        self._batch[int(liquid)].extend(int(i) for i in np.asarray(ids).reshape(-1))

    def _active(self, ids: list) -> np.ndarray:
        """(G,) active indices from a list of input neuron ids (one per group at most: the last wins)."""
        act = np.full(self.G, -1, dtype=np.int64)
        for i in ids:
            act[i // self.group_size] = i
        return act

    def receive(self) -> list[np.ndarray]:
        """Run one tick on the emulator; the liquids' spikes as the host hears them."""
        batch = [self._active(b) for b in self._batch]
        self._batch = [[] for _ in range(self.n_liquids)]
        if self.latency:
            if self._first is None:
                self._first = batch
            self._queue.append(batch)
            batch = self._queue.pop(0) if len(self._queue) > self.latency else self._first
        if self.loss > 0:
            acts = np.stack(batch)
            drop = (self.rng.random(acts.shape) < self.loss) & (acts >= 0)
            self.lost[0] += int(drop.sum())
            batch = list(np.where(drop, -1, acts))
        out = []
        for sim, act in zip(self.sims, batch):
            s = sim.step(act)
            if self.loss > 0:
                h = s & (self.rng.random(s.shape[0]) >= self.loss)
                self.lost[1] += int(s.sum() - h.sum())
                s = h
            out.append(s)
        self.tick += 1
        return out


__all__ = ["Connection", "EmulatedBoard", "HostProcess", "task_from_description"]
