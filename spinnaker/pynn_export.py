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
- a ``NoisyCurrentSource(mean=0, stdev=sigma, dt=time step)`` (dt must equal the time step);
- spike recording, ``timestep`` equal to the description's (2 ms).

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


def build(data, override=True):
    """Set up the simulator and build every liquid; returns the liquid populations. override: pass our
    max_expected_summed_weight so sPyNNaker picks our ring-buffer shifts (False: its own rule)."""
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
            start = data[f"input{{k}}.start"]
            times = data[f"input{{k}}.times"]
            spike_times = [times[start[u]:start[u + 1]].tolist() for u in range(n_in)]
            source = sim.Population(n_in, sim.SpikeSourceArray(spike_times=spike_times), label=f"input{{k}}")
            c = data[f"input{{k}}_exc"]
            sim.Projection(source, liquid, sim.FromListConnector([tuple(r) for r in c.tolist()]),
                           synapse_type=sim.StaticSynapse(), receptor_type="excitatory")
        sigma = float(p("noise_stdev"))
        if sigma > 0:
            liquid.inject(sim.NoisyCurrentSource(mean=0.0, stdev=sigma, start=0.0, stop=float(data["run_ms"]),
                                                 dt=float(data["timestep_ms"])))
        liquid.record("spikes")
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
    a = ap.parse_args(argv)
    data = dict(np.load(HERE / "pynn_network.npz"))
    pops = build(data, override=not a.no_override)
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
    shifts = {{pop.label: shifts_of(pop) for pop in pops}}
    sim.end()
    np.savez(a.out, **out)
    Path(a.out).with_name("shifts.json").write_text(json.dumps(shifts))
    print(json.dumps({{"shifts": shifts}}))


if __name__ == "__main__":
    main()
'''


def network_arrays(desc: D.Description, inputs: Sequence[np.ndarray | None] | None = None,
                   steps: int | None = None) -> dict:
    """The arrays the script reads: per liquid the decoded per-neuron parameters, the E/I and input
    connection lists (pre, post, weight nA magnitude, delay ms), the input spike times (ms) of one
    trial (``inputs[k]``: (T, G) active global input indices, -1 silent) and the noise stdev."""
    dt = desc.dt
    liquids = desc.liquids()
    if inputs is not None and len(inputs) != len(liquids):
        raise ValueError(f"inputs must have one (T, G) array per liquid ({len(liquids)}), got {len(inputs)}")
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
                      steps: int | None = None) -> Path:
    """Write ``pynn_network.py`` and ``pynn_network.npz`` into ``folder``; returns the script's path.

    inputs: per liquid the (T, G) active input indices of the recorded trial (tick k -> spike at
    k dt ms); steps: run length in ticks (default T)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(folder / "pynn_network.npz", **network_arrays(desc, inputs, steps))
    path = folder / "pynn_network.py"
    path.write_text(SCRIPT.format())
    return path


SPYNNAKER_CFG = "[Machine]\nvirtual_board = True\nversion = 5\n"
"""A ``.spynnaker.cfg`` for a virtual board (no hardware): mapping and data generation only."""
