"""The machine resources of an exported network: cores, SDRAM and DTCM per core, synaptic events per tick
and an estimate of CPU cycles per tick against the time step's budget.

Counted from the description (exact for our format):

- cores: each population's slices of at most ``neurons_per_core`` neurons (liquids and the input
  ``SpikeSourceArray`` populations);
- synaptic words per target core, from the stored (source core, target core) blocks of rows;
- synaptic events per tick per core (``events``): measured from a trial's spike rasters and the
  input indices it sent: every spike of a source neuron delivers its row's words that target the
  core (recurrent and input rows).

Estimated (a stated size model; sPyNNaker's own sizes differ in headers and alignment):

- SDRAM per core: the synaptic matrix, ``4 (words + 3 rows)`` bytes (one 32-bit word per synapse and a
  3-word header per row, sPyNNaker's static row layout, synapse_row.h), the neuron parameters
  (``4 WORDS_PER_NEURON n`` bytes) and the spike recording (``4 (ceil(n / 32) + 1)`` bytes per tick);
- DTCM per core (64 KB on SpiNNaker 1): the neuron state (``4 WORDS_PER_NEURON n``), the two uint16 ring
  buffers (``2 x slots x n x 2`` bytes), a noise source (9 words) and two DMA row buffers of the
  longest row;
- CPU cycles per tick: ``n cycles_neuron + n cycles_noise + spikes_in cycles_row + events cycles_event
  + cycles_tick`` (:class:`CostModel`; its constants are assumptions of the order of magnitude, not
  measurements on a board) against ``clock_hz x time step``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from . import description as D

WORDS_PER_NEURON = 16
"""Neuron state words per IF_curr_exp neuron: LIF 8 (V, V_rest, R, exp_TC, I_offset, refract timer, V_reset,
T_refract), exponential synapses 2 x 3 (decay, init, current), the static threshold 1, the neuron's
current-source index 1."""
ROW_HEADER_WORDS = 3
DTCM_BYTES = 64 * 1024


@dataclass(frozen=True)
class CostModel:
    """CPU cycles of one core's tick (assumed, see the module docstring) and the clock."""

    clock_hz: float = 200e6
    cycles_neuron: float = 120.0
    cycles_noise: float = 60.0
    cycles_row: float = 250.0
    cycles_event: float = 25.0
    cycles_tick: float = 2000.0


def _rows_per_core(desc: D.Description, pop: str) -> list[dict]:
    """Per target core of ``pop``: {"recurrent" | "input": (n_pre,) words of each source neuron's row}."""
    p = desc.population(pop)
    n_cores = len(p["cores"])
    per_core = [dict() for _ in range(n_cores)]
    for pr in desc.incoming(pop):
        pre = desc.population(pr["pre"])
        kind = "recurrent" if pr["pre"] == pop else "input"
        rows, blocks = desc.arrays[f"{pr['name']}.rows"], desc.arrays[f"{pr['name']}.blocks"]
        for b in blocks:
            _, tc, slo, shi, _, ro = (int(x) for x in b)
            w = per_core[tc].setdefault(kind, np.zeros(int(pre["n"]), dtype=np.int64))
            w[slo:shi] += np.diff(rows[ro:ro + shi - slo + 1])
    return per_core


def resources(desc: D.Description, rasters: Sequence[np.ndarray] | None = None,
              inputs: Sequence[np.ndarray] | None = None, cost: CostModel = CostModel(),
              ticks: int | None = None) -> dict:
    """The resource table of ``desc``: per liquid and core the neurons, synaptic words and rows, SDRAM and
    DTCM estimates, and (with a trial's ``rasters[k]`` (T, N) bool and ``inputs[k]`` (T, G) input indices)
    the synaptic events per tick (mean, max) and the estimated cycles per tick (mean, max) against the
    budget. ticks: the recording length for the SDRAM estimate (default the trial's T, else 1000)."""
    liquids = desc.liquids()
    for name, xs in (("rasters", rasters), ("inputs", inputs)):
        if xs is not None and len(xs) != len(liquids):
            raise ValueError(f"{name} must hold one array per liquid ({len(liquids)}), got {len(xs)}")
    budget = cost.clock_hz * desc.dt / 1000.0
    T = ticks if ticks is not None else (np.asarray(rasters[0]).shape[0] if rasters is not None else 1000)
    out = {"time_step_ms": desc.dt, "budget_cycles": budget, "cost_model": asdict(cost), "ticks_recorded": int(T),
           "populations": [], "totals": {}}
    noise = {e["population"] for e in desc.manifest.get("noise", []) if e.get("stdev", 0)}
    n_cores_total = 0
    for k, pop in enumerate(liquids):
        p = desc.population(pop)
        sp = desc.synapse_params(pop)
        slots = int(sp["delay_slots"])
        per_core = _rows_per_core(desc, pop)
        cores = []
        for c, (lo, hi) in enumerate(p["cores"]):
            n = hi - lo
            words = sum(int(w.sum()) for w in per_core[c].values())
            rows = sum(int((w > 0).sum()) for w in per_core[c].values())
            longest = max((int(w.max()) for w in per_core[c].values() if w.size), default=0)
            sdram = 4 * (words + ROW_HEADER_WORDS * rows) + 4 * WORDS_PER_NEURON * n + 4 * (math.ceil(n / 32) + 1) * int(T)
            dtcm = 4 * WORDS_PER_NEURON * n + 2 * slots * n * 2 + (36 if pop in noise else 0) + 2 * 4 * longest
            row = {"core": c, "neurons": n, "synaptic_words": words, "rows": rows, "longest_row": longest,
                   "sdram_bytes": sdram, "dtcm_bytes": dtcm, "dtcm_fraction": dtcm / DTCM_BYTES}
            if rasters is not None:
                spk = np.asarray(rasters[k], dtype=bool)
                rec = per_core[c].get("recurrent", np.zeros(spk.shape[1], np.int64))
                ev = spk.astype(np.int64) @ rec
                n_in = spk.astype(np.int64) @ (rec > 0)
                if inputs is not None and "input" in per_core[c]:
                    act = np.asarray(inputs[k], dtype=np.int64)
                    w_in = per_core[c]["input"]
                    ev = ev + np.where(act >= 0, w_in[np.maximum(act, 0)], 0).sum(axis=1)
                    n_in = n_in + np.where(act >= 0, w_in[np.maximum(act, 0)] > 0, False).sum(axis=1)
                cyc = (n * cost.cycles_neuron + (n * cost.cycles_noise if pop in noise else 0) + n_in * cost.cycles_row
                       + ev * cost.cycles_event + cost.cycles_tick)
                row.update(events_mean=float(ev.mean()), events_max=int(ev.max()), rows_in_mean=float(n_in.mean()),
                           cycles_mean=float(cyc.mean()), cycles_max=float(cyc.max()),
                           budget_fraction_mean=float(cyc.mean() / budget), budget_fraction_max=float(cyc.max() / budget))
            cores.append(row)
        n_cores_total += len(cores)
        in_pops = [desc.population(pr["pre"]) for pr in desc.incoming(pop) if pr["pre"] != pop]
        n_in_cores = sum(len(q["cores"]) for q in in_pops)
        n_cores_total += n_in_cores
        out["populations"].append({"population": pop, "n": int(p["n"]), "cores": cores, "input_cores": n_in_cores})
    out["totals"] = {"cores": n_cores_total,
                     "sdram_bytes": sum(c["sdram_bytes"] for q in out["populations"] for c in q["cores"]),
                     "max_dtcm_fraction": max(c["dtcm_fraction"] for q in out["populations"] for c in q["cores"])}
    if rasters is not None:
        out["totals"]["max_budget_fraction"] = max(c["budget_fraction_max"] for q in out["populations"] for c in q["cores"])
    return out


def resources_markdown(res: dict) -> str:
    """The resource table as Markdown."""
    cm = res["cost_model"]
    L = [f"Time step {res['time_step_ms']:g} ms; budget {res['budget_cycles']:.0f} cycles per tick at "
         f"{cm['clock_hz'] / 1e6:.0f} MHz. Cost model (assumed, not measured on a board): {cm['cycles_neuron']:g} "
         f"cycles per neuron update, {cm['cycles_noise']:g} per noise draw, {cm['cycles_row']:g} per incoming spike "
         f"(row fetch), {cm['cycles_event']:g} per synaptic event, {cm['cycles_tick']:g} per tick. SDRAM: synaptic "
         f"rows (1 word per synapse + {ROW_HEADER_WORDS} header words per row), neuron parameters and "
         f"{res['ticks_recorded']} ticks of spike recording; DTCM: neuron state ({WORDS_PER_NEURON} words per neuron), "
         "the two uint16 ring buffers, the noise source and two DMA row buffers.", "",
         "| population | core | neurons | synaptic words | rows | SDRAM (KB) | DTCM (KB, % of 64) | events / tick "
         "(mean, max) | cycles / tick (mean, max) | % of budget (mean, max) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for q in res["populations"]:
        for c in q["cores"]:
            ev = f"{c['events_mean']:.0f}, {c['events_max']}" if "events_mean" in c else ""
            cy = f"{c['cycles_mean']:.0f}, {c['cycles_max']:.0f}" if "cycles_mean" in c else ""
            bf = (f"{100 * c['budget_fraction_mean']:.1f}, {100 * c['budget_fraction_max']:.1f}"
                  if "budget_fraction_mean" in c else "")
            L.append(f"| {q['population']} | {c['core']} | {c['neurons']} | {c['synaptic_words']} | {c['rows']} | "
                     f"{c['sdram_bytes'] / 1024:.1f} | {c['dtcm_bytes'] / 1024:.1f} ({100 * c['dtcm_fraction']:.0f} %) | "
                     f"{ev} | {cy} | {bf} |")
    t = res["totals"]
    L += ["", f"Total: {t['cores']} cores (liquid and input-source cores), {t['sdram_bytes'] / 1024:.0f} KB SDRAM "
          f"(liquid cores); the fullest core uses {100 * t['max_dtcm_fraction']:.0f} % of its DTCM"
          + (f" and at most {100 * t['max_budget_fraction']:.1f} % of the tick's cycle budget." if "max_budget_fraction" in t
             else ".")]
    return "\n".join(L) + "\n"


__all__ = ["CostModel", "resources", "resources_markdown"]
