"""A standalone PyNN 0.13 script for sPyNNaker 7.4.1 from a SpiNNaker description.

:func:`write_pynn_script` writes two files into a folder: ``pynn_network.npz`` (plain numpy arrays)
and ``pynn_network.py``, a script that needs only numpy and PyNN (``pyNN.spiNNaker``, i.e. the
``spinnaker`` extra: ``pip install "pynn==0.13.0" "spynnaker==1!7.4.1"``) and builds, per liquid:

- an ``IF_curr_exp`` population with per-neuron parameters (the description's s16.15 values decoded,
  so sPyNNaker's host re-encodes them to the same bits), ``max_expected_summed_weight`` set to ours so
  that it chooses our ring-buffer shifts, and the initial v of the recorded trial;
- ``FromListConnector`` projections split into ``excitatory`` and ``inhibitory`` (weights as
  magnitudes -- sPyNNaker drops signs -- and delays in ms), decoded from the synaptic words, so the
  host's ``rint(|w| 2^(15 - shift))`` reproduces our weight fields;
- the recorded input of one trial as a ``SpikeSourceArray`` with its projection;
- one ``NoisyCurrentSource(mean=0, stdev=sigma, dt=time step)`` per core's slice of the liquid
  (``PopulationView.inject``; dt must equal the time step), each with an explicit seed set by
  ``set_parameters(seed=...)``: 4 mars_kiss64 words recorded in the data (``liquid<k>.noise_seeds``,
  also ``noise_seeds.json``). sPyNNaker 7.4.1 would otherwise draw the seed from an unseeded
  ``RandomState`` (not reproducible) and write one source's seed to every core (neurons i and i + 256
  get the same noise). With the recorded seeds an open-loop run on a board can be compared spike for
  spike with the emulator (``noise="chip"``, ``chip_noise.source_seed``);
- spike recording (and with ``--record-v`` the membrane, which sPyNNaker records before the tick's
  update: the emulator's ``v_recording="before"``), ``timestep`` equal to the description's (2 ms).

:func:`write_live_script` writes a second script, ``pynn_live.py``, that runs the closed loop live
(see its docstring, :data:`LIVE_SCRIPT`): the same liquids with ``SpikeInjector`` input populations and
live output, and the host process of :mod:`spinnaker.live`.

The readout is not part of the script: SpiNNaker has no readout; the host computes it from the
recorded (or live) spikes. Run it as ``python pynn_network.py [--out spikes.npz]``; it saves the
spikes per liquid and the ring-buffer shifts sPyNNaker chose (``shifts.json``) when it can read them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from . import description as D

SCRIPT = '''"""PyNN 0.13 / sPyNNaker 7.4.1 network exported by lsmarm (spinnaker/pynn_export.py).

Data: pynn_network.npz beside this file. Needs numpy and PyNN with sPyNNaker:
    pip install "pynn==0.13.0" "spynnaker==1!7.4.1"
The readout runs on the host from the recorded spikes (SpiNNaker has no readout).
"""
import argparse
import json
from pathlib import Path

import numpy as np
import pyNN.spiNNaker as sim

HERE = Path(__file__).resolve().parent


def build(data, override=True, live=False, record_v=False):
    """Set up the simulator and build every liquid; returns the liquid populations. override: pass our
    max_expected_summed_weight so sPyNNaker picks our ring-buffer shifts (False: its own rule). live:
    SpikeInjector input populations and live spike output instead of the recorded SpikeSourceArray."""
    sim.setup(timestep=float(data["timestep_ms"]))
    sim.set_number_of_neurons_per_core(sim.IF_curr_exp, int(data["neurons_per_core"]))
    pops = []
    for k in range(int(data["n_liquids"])):
        p = lambda name: data[f"liquid{{k}}.{{name}}"]  # noqa: E731
        cell = sim.IF_curr_exp(cm=p("cm"), tau_m=p("tau_m"), v_rest=p("v_rest"), v_reset=p("v_reset"),
                               v_thresh=p("v_thresh"), tau_refrac=p("tau_refrac"), tau_syn_E=p("tau_syn_E"),
                               tau_syn_I=p("tau_syn_I"), i_offset=p("i_offset"))
        extra = {{"max_expected_summed_weight": [float(x) for x in p("max_expected_summed_weight")]}}
        liquid = sim.Population(int(p("n")), cell, label=f"liquid{{k}}", **({{"additional_parameters": extra}}
                                                                        if override else {{}}))
        liquid.initialize(v=p("v_init"))
        for rec in ("exc", "inh"):
            c = data[f"liquid{{k}}_{{rec}}"]
            if len(c):
                sim.Projection(liquid, liquid, sim.FromListConnector([tuple(r) for r in c.tolist()]),
                               synapse_type=sim.StaticSynapse(),
                               receptor_type="excitatory" if rec == "exc" else "inhibitory")
        if f"input{{k}}_exc" in data:
            n_in = int(data[f"input{{k}}.n"])
            if live:
                source = sim.Population(n_in, sim.external_devices.SpikeInjector(), label=f"input{{k}}")
            else:
                start = data[f"input{{k}}.start"]
                times = data[f"input{{k}}.times"]
                spike_times = [times[start[u]:start[u + 1]].tolist() for u in range(n_in)]
                source = sim.Population(n_in, sim.SpikeSourceArray(spike_times=spike_times), label=f"input{{k}}")
            c = data[f"input{{k}}_exc"]
            sim.Projection(source, liquid, sim.FromListConnector([tuple(r) for r in c.tolist()]),
                           synapse_type=sim.StaticSynapse(), receptor_type="excitatory")
        sigma = float(p("noise_stdev"))
        if sigma > 0:  # one source per core's slice, each with its recorded seed
            for (lo, hi), seed in zip(p("core_slices").tolist(), p("noise_seeds").tolist()):
                src = sim.NoisyCurrentSource(mean=0.0, stdev=sigma, start=0.0, stop=float(data["run_ms"]),
                                             dt=float(data["timestep_ms"]))
                src.set_parameters(seed=tuple(int(w) for w in seed))
                liquid[int(lo):int(hi)].inject(src)
        liquid.record(["spikes", "v"] if record_v else "spikes")
        if live:
            sim.external_devices.activate_live_output_for(liquid, database_notify_port_num=int(data["notify_port"]))
        pops.append(liquid)
    return pops


def shifts_of(pop):
    """The ring-buffer shifts sPyNNaker chose for a population (None if this version hides them)."""
    try:
        v = pop._vertex
        try:
            return [int(s) for s in v.get_ring_buffer_shifts()]
        except TypeError:
            return [int(s) for s in v.get_ring_buffer_shifts(v.incoming_projections)]
    except Exception:
        return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="spikes.npz", help="where to save the recorded spikes (npz)")
    ap.add_argument("--run-ms", type=float, default=None, help="run time in ms (default: the recorded trial)")
    ap.add_argument("--no-override", action="store_true",
                    help="let sPyNNaker choose the ring-buffer shifts by its own rule")
    ap.add_argument("--record-v", action="store_true", help="also record v (sPyNNaker: before each tick's update)")
    a = ap.parse_args(argv)
    data = dict(np.load(HERE / "pynn_network.npz"))
    pops = build(data, override=not a.no_override, record_v=a.record_v)
    sim.run(float(a.run_ms if a.run_ms is not None else data["run_ms"]))
    out = {{}}
    for k, pop in enumerate(pops):
        try:  # a virtual board maps and generates data but records nothing
            st = pop.get_data("spikes").segments[0].spiketrains
        except Exception as e:  # noqa: BLE001
            print(f"no spikes recorded for {{pop.label}}: {{type(e).__name__}}: {{e}}")
            st = []
        out[f"liquid{{k}}.times"] = np.concatenate([np.asarray(s.magnitude, float) for s in st] + [np.zeros(0)])
        out[f"liquid{{k}}.ids"] = np.concatenate([np.full(len(s), i) for i, s in enumerate(st)] + [np.zeros(0, int)])
        if a.record_v:
            try:
                out[f"liquid{{k}}.v"] = np.asarray(pop.get_data("v").segments[0].filter(name="v")[0].magnitude)
            except Exception as e:  # noqa: BLE001
                print(f"no v recorded for {{pop.label}}: {{type(e).__name__}}: {{e}}")
    shifts = {{pop.label: shifts_of(pop) for pop in pops}}
    sim.end()
    np.savez(a.out, **out)
    Path(a.out).with_name("shifts.json").write_text(json.dumps(shifts))
    print(json.dumps({{"shifts": shifts}}))


if __name__ == "__main__":
    main()
'''


def network_arrays(desc: D.Description, inputs: Sequence[np.ndarray | None] | None = None,
                   steps: int | None = None, noise_seeds: Sequence | None = None) -> dict:
    """The arrays the script reads: per liquid the decoded per-neuron parameters, the E/I and input
    connection lists (pre, post, weight nA magnitude, delay ms), the input spike times (ms) of one
    trial (``inputs[k]``: (T, G) active global input indices, -1 silent), the noise stdev, the cores'
    slices and the noise sources' seeds (``noise_seeds[k]``: one 4-word mars_kiss64 seed per core;
    default ``emulator.noise_seeds(trial seed, cores)`` with the description's recorded trial seeds,
    else the liquid's index)."""
    from .emulator import noise_seeds as default_seeds

    dt = desc.dt
    liquids = desc.liquids()
    if inputs is not None and len(inputs) != len(liquids):
        raise ValueError(f"inputs must have one (T, G) array per liquid ({len(liquids)}), got {len(inputs)}")
    if noise_seeds is not None and len(noise_seeds) != len(liquids):
        raise ValueError(f"noise_seeds must have one list of per-core seeds per liquid ({len(liquids)}), "
                         f"got {len(noise_seeds)}")
    trial_seeds = desc.manifest.get("meta", {}).get("trial_seeds")
    T = int(steps) if steps is not None else (max(np.asarray(a).shape[0] for a in inputs if a is not None)
                                                 if inputs is not None and any(a is not None for a in inputs) else 1000)
    out = {"timestep_ms": np.float64(dt), "neurons_per_core": np.int64(desc.neurons_per_core),
           "n_liquids": np.int64(len(liquids)), "run_ms": np.float64(T * dt)}
    noise = {e["population"]: e for e in desc.manifest.get("noise", [])}
    for k, pop in enumerate(liquids):
        prm = desc.neuron_params(pop)
        for name in D.NEURON_PARAMS:
            out[f"{pop}.{name}"] = D.from_s1615(prm[name])
        out[f"{pop}.n"] = np.int64(desc.population(pop)["n"])
        sp = desc.synapse_params(pop)
        out[f"{pop}.max_expected_summed_weight"] = np.asarray(sp["max_expected_summed_weight"], float)
        out[f"{pop}.shifts"] = np.asarray(sp["shifts"], np.int64)
        out[f"{pop}.noise_stdev"] = np.float64(D.from_s1615(noise[pop]["stdev"]) if pop in noise else 0.0)
        cores = desc.population(pop)["cores"]
        out[f"{pop}.core_slices"] = np.asarray(cores, dtype=np.int64).reshape(-1, 2)
        seeds = (noise_seeds[k] if noise_seeds is not None else
                 default_seeds(int(trial_seeds[k]) if trial_seeds is not None else k, len(cores)))
        seeds = np.asarray(seeds, dtype=np.int64)
        if seeds.shape != (len(cores), 4) or seeds.min() < 0 or seeds.max() > 0xFFFFFFFF:
            raise ValueError(f"noise_seeds[{k}] must be {len(cores)} seeds of 4 words in [0, 2**32 - 1]")
        out[f"{pop}.noise_seeds"] = seeds.astype(np.uint32)
        for pr in desc.incoming(pop):
            syn = desc.projection_synapses(pr)
            out[pr["name"]] = np.stack([syn["pre"].astype(float), syn["post"].astype(float), syn["weight"],
                                        syn["delay"] * dt], axis=1).reshape(-1, 4)
            pre = desc.population(pr["pre"])
            if pre["kind"] == "SpikeSourceArray":
                n_in = int(pre["n"])
                act = None if inputs is None else inputs[k]
                times = [[] for _ in range(n_in)]
                if act is not None:
                    act = np.asarray(act, dtype=np.int64)
                    for t, row in enumerate(act[:T]):
                        for u in np.unique(row[row >= 0]):
                            times[int(u)].append(t * dt)
                out[f"{pr['pre']}.n"] = np.int64(n_in)
                out[f"{pr['pre']}.start"] = np.concatenate([[0], np.cumsum([len(x) for x in times])]).astype(np.int64)
                out[f"{pr['pre']}.times"] = np.asarray([x for xs in times for x in xs], dtype=np.float64)
    return out


def write_pynn_script(desc: D.Description, folder: str | Path, inputs: Sequence[np.ndarray | None] | None = None,
                      steps: int | None = None, noise_seeds: Sequence | None = None) -> Path:
    """Write ``pynn_network.py`` and ``pynn_network.npz`` (and ``noise_seeds.json``) into ``folder``;
    returns the script's path.

    inputs: per liquid the (T, G) active input indices of the recorded trial (tick k -> spike at
    k dt ms); steps: run length in ticks (default T); noise_seeds: see :func:`network_arrays`."""
    import json

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arrays = network_arrays(desc, inputs, steps, noise_seeds)
    arrays["notify_port"] = np.int64(LIVE_NOTIFY_PORT)
    np.savez(folder / "pynn_network.npz", **arrays)
    seeds = {pop: {"core_slices": arrays[f"{pop}.core_slices"].tolist(), "seeds": arrays[f"{pop}.noise_seeds"].tolist()}
             for pop in desc.liquids()}
    (folder / "noise_seeds.json").write_text(json.dumps(seeds, indent=1) + "\n")
    path = folder / "pynn_network.py"
    path.write_text(SCRIPT.format())
    return path


LIVE_NOTIFY_PORT = 19999
"""The port the live script's host connection listens on for sPyNNaker's database notification."""

LIVE_SCRIPT = '''"""The closed loop live on SpiNNaker (PyNN 0.13 / sPyNNaker 7.4.1), exported by lsmarm.

The liquids of pynn_network.py (same data, pynn_network.npz), with per liquid:
- its input population as an ``external_devices.SpikeInjector`` (the host injects the input code's
  active neurons with ``SpynnakerLiveSpikesConnection.send_spikes``, EIEIO over UDP);
- its spikes sent to the host live (``external_devices.activate_live_output_for``: a LivePacketGather
  core sends EIEIO packets during each tick);
- the host process (lsmarm's spinnaker.live.HostProcess, from the lsmarm sources at --lsmarm): the
  membrane filter, the readouts, the de-normalisation and the ensemble mean, and the next inputs; the
  commanded joints are saved (--out). A robot moved live is a ``robot(k, command)`` callable given to
  HostProcess (the Baxter SDK's joint-position command, or a MuJoCo viewer); this script passes none.

Lock step (default): ``external_devices.run_sync(run, sync_time=dt)`` pauses the cores after every tick
until the host calls ``continue_simulation()``: the host's compute and the network add wall-clock time,
not ticks (the emulator's host_latency 0). What each facility adds, from sPyNNaker 7.4.1's code (not
measured on a board): an injected spike is sent by the injector at its next timer tick and acts one
tick later through the delay-1 projection (the emulator's lock step: inputs computed from the spikes
of tick k - 1 are sent at tick k and act at k + 1); the live output's packets leave during their tick
(network latency only). ``--real-time`` runs without pauses: the host's compute and the round trip
then delay the inputs by about ceil((host + network ms) / dt) ticks (the emulator's host_latency d).

``--map-only`` builds the network and runs a few ticks without a host connection (a virtual board maps
it and generates its data; nothing is injected or received).
"""
import argparse
import json
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyNN.spiNNaker as sim

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from pynn_network import build  # noqa: E402


class SpynnakerConnection:
    """spinnaker.live's Connection on a board: send to the SpikeInjectors, receive the live output."""

    def __init__(self, n_liquids, dt_ms, notify_port, timeout_s=0.05):
        self.n_liquids, self.dt, self.timeout = n_liquids, dt_ms, timeout_s
        self.n = None
        self.tick = 0
        self.got = {{}}
        self.cv = threading.Condition()
        self.started = threading.Event()
        labels = [f"liquid{{k}}" for k in range(n_liquids)]
        self.conn = sim.external_devices.SpynnakerLiveSpikesConnection(
            receive_labels=labels, send_labels=[f"input{{k}}" for k in range(n_liquids)], local_port=notify_port)
        for k, lab in enumerate(labels):
            self.conn.add_receive_callback(lab, self._spikes(k))
        self.conn.add_start_resume_callback("input0", lambda *a: self.started.set())

    def _spikes(self, k):
        def cb(label, t, ids):
            with self.cv:
                self.got.setdefault(int(t), {{}}).setdefault(k, []).extend(int(i) for i in ids)
                self.cv.notify_all()
        return cb

    def send(self, liquid, ids):
        if len(ids):
            self.conn.send_spikes(f"input{{liquid}}", [int(i) for i in ids])

    def receive(self):
        """Release the board for one tick (lock step) and return that tick's spikes as heard."""
        if self.tick > 0:
            sim.external_devices.continue_simulation()
        deadline = time.monotonic() + self.timeout
        with self.cv:  # spikes of this tick until one of a later tick arrives or the timeout passes
            while not any(t > self.tick for t in self.got) and time.monotonic() < deadline:
                self.cv.wait(max(0.0, deadline - time.monotonic()))
            heard = self.got.pop(self.tick, {{}})
        self.tick += 1
        return [np.isin(np.arange(self.n[k]), heard.get(k, [])) for k in range(self.n_liquids)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=None, help="ticks to run (default the recorded trial's)")
    ap.add_argument("--lsmarm", default=LSMARM, help="the lsmarm sources (for spinnaker.live; default the exporting copy)")
    ap.add_argument("--map-only", action="store_true", help="map and run a few ticks without a host (virtual board)")
    ap.add_argument("--real-time", action="store_true", help="no pauses: the board runs in real time")
    ap.add_argument("--out", default="live.npz", help="where to save the command and the inputs sent")
    a = ap.parse_args(argv)
    data = dict(np.load(HERE / "pynn_network.npz"))
    dt = float(data["timestep_ms"])
    steps = int(a.steps if a.steps is not None else round(float(data["run_ms"]) / dt))
    pops = build(data, live=True)
    if a.map_only:
        sim.run(10 * dt)
        sim.end()
        print(json.dumps({{"mapped": [p.label for p in pops]}}))
        return
    sys.path.insert(0, a.lsmarm)
    from spinnaker.description import load
    from spinnaker.live import HostProcess, task_from_description

    task, sizes = task_from_description(load(HERE), steps)
    conn = SpynnakerConnection(len(pops), dt, int(data["notify_port"]))
    conn.n = sizes
    sim.external_devices.add_database_socket_address("localhost", conn.conn.local_port, None)
    runner = threading.Thread(target=(sim.run if a.real_time else
                                      lambda t: sim.external_devices.run_sync(t, dt)), args=(steps * dt,))
    runner.start()
    conn.started.wait()
    res = HostProcess(task, sizes, dt).run(conn, steps)
    runner.join()
    sim.end()
    np.savez(a.out, **res)
    print(json.dumps({{"steps": steps, "out": a.out}}))


LSMARM = {lsmarm!r}

if __name__ == "__main__":
    main()
'''


def write_live_script(folder: str | Path, lsmarm_path: str | Path | None = None) -> Path:
    """Write ``pynn_live.py`` beside ``pynn_network.py`` (:func:`write_pynn_script` first: the live script
    builds its network); lsmarm_path: the lsmarm sources the host imports (default this copy's)."""
    folder = Path(folder)
    if not (folder / "pynn_network.py").exists():
        raise ValueError(f"{folder} has no pynn_network.py: write_pynn_script first")
    src = Path(lsmarm_path) if lsmarm_path is not None else Path(__file__).resolve().parents[1]
    path = folder / "pynn_live.py"
    path.write_text(LIVE_SCRIPT.format(lsmarm=str(src)))
    return path


SPYNNAKER_CFG = "[Machine]\nvirtual_board = True\nversion = 5\n"
"""A ``.spynnaker.cfg`` for a virtual board (no hardware): mapping and data generation only."""
