"""Export LiquidSpecs (+ input code, noise and trained readouts) to a SpiNNaker description.

:func:`describe` builds the in-memory :class:`~spinnaker.description.Description` and its
quantisation report; :func:`export` also writes it (and the report) to a folder. The format and
every conversion rule are documented in :mod:`spinnaker.description`.

Population names: liquid ``k`` is ``liquid<k>`` (IF_curr_exp), its input code ``input<k>``
(SpikeSourceArray); projections ``liquid<k>_exc`` / ``liquid<k>_inh`` (recurrent, split by the
presynaptic neuron's type) and ``input<k>_exc``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from lsmarm.encoding import PopulationCode
from lsmarm.liquid import LiquidSpec, TrialConstants, trial_constants

from . import description as D


def _check_spec(k: int, spec: LiquidSpec) -> None:
    if not isinstance(spec, LiquidSpec):
        raise ValueError(f"specs[{k}] must be a LiquidSpec, got {type(spec).__name__}")
    if spec.stp:
        raise ValueError(f"specs[{k}].stp=True: short-term plasticity is not part of IF_curr_exp with static "
                         "synapses; export a spec with stp=False")
    if spec.v_reset_per_spike:
        raise ValueError(f"specs[{k}].v_reset_per_spike=True: IF_curr_exp resets to a fixed per-neuron v_reset")


def _param_arrays(spec: LiquidSpec, c: TrialConstants, dt: float) -> tuple[dict, dict]:
    """Float (N,) IF_curr_exp parameters of a liquid and their raw s16.15 conversion."""
    p = spec.params
    n = spec.n
    full = lambda x: np.full(n, float(x))  # noqa: E731
    flt = {"v_init": np.asarray(c.v_init, float), "v_rest": full(p.v_rest), "cm": full(p.cm), "tau_m": full(p.tau_m),
           "i_offset": np.asarray(c.i_offset, float), "v_reset": np.asarray(c.v_reset, float),
           "tau_refrac": spec.tau_refrac.astype(float), "v_thresh": full(p.v_thresh),
           "tau_syn_E": full(p.tau_syn_E), "tau_syn_I": full(p.tau_syn_I), "time_step": full(dt)}
    raw = {k: D.to_s1615(v, k) for k, v in flt.items()}
    return flt, raw


def _max_summed(spec: LiquidSpec, proj_in, code: PopulationCode | None) -> np.ndarray:
    """Worst-case summed weight per tick (nA) per neuron and type: (2, N)."""
    n = spec.n
    out = np.zeros((2, n))
    inh_pre = spec.inhibitory[spec.pre]
    np.add.at(out[D.EXC], spec.post[~inh_pre], np.abs(spec.weight[~inh_pre]))
    np.add.at(out[D.INH], spec.post[inh_pre], np.abs(spec.weight[inh_pre]))
    if proj_in is not None:
        G, M = code.n_groups, code.group_size
        best = np.zeros((G, n))
        for u in range(proj_in.n_inputs):
            s = slice(proj_in.start[u], proj_in.start[u + 1])
            g = u // M
            np.maximum.at(best[g], proj_in.post[s], np.abs(proj_in.weight[s]))
        out[D.EXC] += best.sum(0)
    return out


def _blocks(pre, post, wfield, dticks, syn_type, n_pre, n_post, npc, ib, db):
    """Rows of 32-bit words per (source core, target core): (words, rows, blocks)."""
    pre_cores = D.split_cores(n_pre, npc)
    post_cores = D.split_cores(n_post, npc)
    words_all, rows_all, blocks = [], [], []
    n_words = 0
    n_rows = 0
    order = np.lexsort((post, pre))  # by pre, then post (stable for duplicates)
    pre, post, wfield, dticks = pre[order], post[order], wfield[order], dticks[order]
    core_of_post = post // npc
    for sc, (slo, shi) in enumerate(pre_cores):
        for tc, (tlo, thi) in enumerate(post_cores):
            sel = (pre >= slo) & (pre < shi) & (core_of_post == tc)
            if not sel.any():
                continue
            p, q = pre[sel], post[sel]
            w = D.encode_words(wfield[sel], dticks[sel], np.full(p.size, syn_type), q - tlo, ib, db)
            counts = np.bincount(p - slo, minlength=shi - slo)
            rows = n_words + np.concatenate([[0], np.cumsum(counts)])
            blocks.append([sc, tc, slo, shi, tlo, n_rows])
            words_all.append(w)
            rows_all.append(rows.astype(np.int64))
            n_words += w.size
            n_rows += rows.size
    words = np.concatenate(words_all).astype(np.uint32) if words_all else np.zeros(0, np.uint32)
    rows = np.concatenate(rows_all) if rows_all else np.zeros(0, np.int64)
    return words, rows, np.array(blocks, dtype=np.int64).reshape(-1, 6)


def _quantise_weights(w: np.ndarray, shift: int) -> tuple[np.ndarray, dict]:
    """Host weight fields rint(|w| 2^(15 - shift)) & 0xFFFF and the projection's report entry."""
    a = np.abs(w)
    f = np.rint(a * 2.0 ** (15 - shift))
    masked = f > 0xFFFF
    field = (f.astype(np.int64) & 0xFFFF)
    back = field * 2.0 ** (shift - 15)
    nz = a > 0
    zero = (field == 0) & nz
    rel = np.abs(back[nz & ~zero] - a[nz & ~zero]) / a[nz & ~zero]
    rep = {"n_synapses": int(w.size), "n_zero": int(zero.sum()), "n_masked": int(masked.sum()),
           "max_rel_error": float(rel.max()) if rel.size else 0.0,
           "abs_weight_lost_nA": float(a[zero].sum()), "abs_weight_nA": float(a.sum()),
           "weight_lsb_nA": 2.0 ** (shift - 15)}
    return field, rep


def describe(specs: Sequence[LiquidSpec], code: PopulationCode | None = None, *,
             constants: Sequence[TrialConstants] | None = None, trial_seed: int = 0,
             noise_sigma: float | None = None, neurons_per_core: int = 256,
             max_expected_summed_weight: Sequence[float] | None = None, input_delay_ticks: int = 1,
             readouts: Sequence[tuple] | None = None, bias=None, range_=None, start=None, mode: str | None = None,
             synapse_alive: Sequence[np.ndarray | None] | None = None, meta: dict | None = None) -> D.Description:
    """The description of liquids ``specs`` with input ``code`` (see :mod:`spinnaker.description`).

    constants: per liquid the trial's (v_init, i_offset, v_reset); default
    ``trial_constants(spec, default_rng(trial_seed))``. noise_sigma: NoisyCurrentSource stdev (nA;
    default each spec's ``params.i_noise``). neurons_per_core: core size (1..256).
    max_expected_summed_weight: (exc, inh) nA, overrides the worst-case rule for every liquid.
    input_delay_ticks: delay of the input projection (ticks, >= 1). readouts: per liquid
    (coef (J, N), intercept (J,)) -- or one over the concatenated states for ``mode='monolithic'`` --
    with bias, range_ (J,) rad and start (J,) rad. synapse_alive: per liquid an optional (S,) bool mask
    of synapses kept (damage); the shifts stay those of the intact liquid.
    """
    specs = list(specs)
    if not specs:
        raise ValueError("specs must hold at least one LiquidSpec")
    for k, s in enumerate(specs):
        _check_spec(k, s)
    dt = float(specs[0].params.dt)
    for k, s in enumerate(specs):
        if float(s.params.dt) != dt:
            raise ValueError(f"specs[{k}].params.dt={s.params.dt} differs from specs[0] ({dt} ms)")
    ts_us = dt * 1000.0
    if abs(ts_us - round(ts_us)) > 1e-9 or round(ts_us) < 1:
        raise ValueError(f"dt={dt} ms is not a whole number of microseconds >= 1")
    ts_us = int(round(ts_us))
    npc = int(neurons_per_core)
    if not 1 <= npc <= 256:
        raise ValueError(f"neurons_per_core={neurons_per_core} is out of range; allowed [1, 256]")
    if int(input_delay_ticks) < 1:
        raise ValueError(f"input_delay_ticks={input_delay_ticks} is out of range; allowed [1, 32]")
    if max_expected_summed_weight is not None:
        mesw = [float(x) for x in max_expected_summed_weight]
        if len(mesw) != 2 or min(mesw) < 0:
            raise ValueError(f"max_expected_summed_weight={max_expected_summed_weight!r} must be (exc, inh) >= 0 nA")
    if constants is not None and len(constants) != len(specs):
        raise ValueError(f"constants must have one TrialConstants per liquid ({len(specs)}), got {len(constants)}")
    ib = D.idx_bits(npc)
    man = {"format": D.FORMAT, "version": D.VERSION, "time_step_us": ts_us, "neurons_per_core": npc,
           "timestep_ms": dt, "model": "IF_curr_exp", "spynnaker": "1!7.4.1", "pynn": "0.13.0",
           "populations": [], "projections": [], "noise": [], "meta": dict(meta or {})}
    arrays: dict = {}
    report = {"populations": {}, "projections": {}, "bee_differences": list(D.BEE_DIFFERENCES)}
    if code is not None:
        man["input_code"] = {"n_groups": code.n_groups, "group_size": code.group_size, "slice_size": code.slice_size,
                             "amplitude_nA": code.amplitude, "sigma": code.sigma, "center_scale": code.center_scale,
                             "excitatory_only": bool(code.excitatory_only), "names": list(code.names),
                             "note": "host encoder: per tick, per group the input neuron nearest "
                                     "(value - bias)/range on the grid fires (argmin |grid - value|)"}
        arrays["code.grids"] = np.asarray(np.stack([np.asarray(g, float) for g in code.grids]), dtype=np.float64)
    for k, spec in enumerate(specs):
        name = f"liquid{k}"
        c = constants[k] if constants is not None else trial_constants(spec, np.random.default_rng(trial_seed))
        flt, raw = _param_arrays(spec, c, dt)
        der = D.chip_constants(raw)
        for key, v in raw.items():
            arrays[f"{name}.{key}"] = v
        for key, v in der.items():
            arrays[f"{name}.{key}"] = v
        proj_in = code.projection(spec.inhibitory) if code is not None else None
        alive = None if synapse_alive is None or synapse_alive[k] is None else np.asarray(synapse_alive[k], bool)
        if alive is not None and alive.shape != (spec.n_synapses,):
            raise ValueError(f"synapse_alive[{k}] must be shaped ({spec.n_synapses},), got {alive.shape}")
        summed = _max_summed(spec, proj_in, code)
        W = [float(summed[t].max()) if summed.shape[1] else 0.0 for t in (D.EXC, D.INH)]
        if max_expected_summed_weight is not None:
            W = mesw
        shifts = [D.weight_shift(w) for w in W]
        for t, s in enumerate(shifts):
            if s > D.MAX_SHIFT:
                raise ValueError(f"liquid {k}: the {D.RECEPTORS[t]} summed weight {W[t]:g} nA needs shift {s} > "
                                 f"{D.MAX_SHIFT}; it does not fit in s16.15")
        # delays
        dticks = np.maximum(1, np.rint(spec.delay / dt).astype(np.int64))
        max_d = max(int(dticks.max()) if dticks.size else 1, int(input_delay_ticks) if code is not None else 1)
        slots = D.delay_slots(max_d, npc)
        db = int(np.log2(slots))
        inh_pre = spec.inhibitory[spec.pre]
        wrong = (inh_pre & (spec.weight > 0)) | (~inh_pre & (spec.weight < 0))
        if wrong.any():
            raise ValueError(f"specs[{k}]: {int(wrong.sum())} synapses have a weight whose sign disagrees with their "
                             "presynaptic neuron's type; the chip drops signs, so they cannot be exported")
        headroom = []
        for t in (D.EXC, D.INH):
            worst = summed[t].max() * 2.0 ** (15 - shifts[t]) if summed.shape[1] else 0.0
            headroom.append(float(worst / 0xFFFF))
        pop = {"name": name, "kind": "IF_curr_exp", "n": spec.n, "cores": D.split_cores(spec.n, npc),
               "inhibitory": np.nonzero(spec.inhibitory)[0].tolist(),
               "synapses": {"shifts": shifts, "max_expected_summed_weight": W, "delay_slots": slots,
                            "delay_bits": db, "idx_bits": ib,
                            "ring_buffer_entries": 2 ** (ib + D.TYPE_BITS + db)},
               "semantics_of_source_spec": spec.semantics, "source_meta": _jsonable(spec.meta)}
        man["populations"].append(pop)
        sigma = spec.params.i_noise if noise_sigma is None else float(noise_sigma)
        if not sigma >= 0:
            raise ValueError(f"noise_sigma={noise_sigma} is out of range; allowed [0, inf) nA")
        man["noise"].append({"population": name, "model": "NoisyCurrentSource", "mean_nA": 0.0, "stdev_nA": sigma,
                             "mean": int(D.to_s1615(0.0)), "stdev": int(D.to_s1615(sigma, "noise_sigma")),
                             "dt_ms": dt, "start_ms": 0.0, "stop_ms": None,
                             "note": "the chip draws mean + stdev * N(0, 1) per tick per neuron (s16.15, "
                                     "truncating multiply); dt must equal the time step"})
        prep = {"shifts": shifts, "max_expected_summed_weight": W,
                "weight_lsb_nA": [2.0 ** (s - 15) for s in shifts], "ring_buffer_headroom": headroom,
                "delay_slots": slots, "parameters": {}, "derived": {}}
        for key in D.NEURON_PARAMS:
            err = np.abs(D.from_s1615(raw[key]) - flt[key])
            prep["parameters"][key] = {"max_abs_error": float(err.max()), "changed": int((err > 0).sum()), "n": spec.n}
        prep["derived"] = _derived_report(spec, der, dt)
        report["populations"][name] = prep
        # recurrent projections
        keep = np.ones(spec.n_synapses, bool) if alive is None else alive
        for t, rec in ((D.EXC, "exc"), (D.INH, "inh")):
            sel = keep & (inh_pre == (t == D.INH))
            field, qrep = _quantise_weights(spec.weight[sel], shifts[t])
            nzf = field > 0
            pname = f"{name}_{rec}"
            words, rows, blocks = _blocks(spec.pre[sel][nzf], spec.post[sel][nzf], field[nzf], dticks[sel][nzf], t,
                                          spec.n, spec.n, npc, ib, db)
            _store_proj(man, arrays, pname, name, name, t, words, rows, blocks, dticks[sel])
            report["projections"][pname] = qrep
        if code is not None:
            iname = f"input{k}"
            man["populations"].append({"name": iname, "kind": "SpikeSourceArray", "n": code.n_inputs,
                                       "cores": D.split_cores(code.n_inputs, npc), "liquid": name,
                                       "note": "spikes chosen by the host encoder every tick (live injection)"})
            pre_in = np.repeat(np.arange(proj_in.n_inputs), np.diff(proj_in.start))
            field, qrep = _quantise_weights(proj_in.weight, shifts[D.EXC])
            nzf = field > 0
            d_in = np.full(pre_in.size, int(input_delay_ticks), dtype=np.int64)
            words, rows, blocks = _blocks(pre_in[nzf], proj_in.post[nzf], field[nzf], d_in[nzf], D.EXC,
                                          code.n_inputs, spec.n, npc, ib, db)
            _store_proj(man, arrays, f"{iname}_exc", iname, name, D.EXC, words, rows, blocks, d_in)
            report["projections"][f"{iname}_exc"] = qrep
    if readouts is not None:
        _add_readouts(man, arrays, report, specs, readouts, bias, range_, start, mode)
    return D.validate(D.Description(man, arrays, report))


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def _store_proj(man, arrays, pname, pre, post, t, words, rows, blocks, dticks):
    man["projections"].append({"name": pname, "pre": pre, "post": post, "receptor": D.RECEPTORS[t], "type": t,
                               "n_words": int(words.size),
                               "delay_ticks": [int(dticks.min()), int(dticks.max())] if dticks.size else [1, 1],
                               "connector": "FromListConnector"})
    arrays[f"{pname}.words"] = words
    arrays[f"{pname}.rows"] = rows
    arrays[f"{pname}.blocks"] = blocks


def _derived_report(spec: LiquidSpec, der: dict, dt: float) -> dict:
    p = spec.params
    out = {}
    exact = {"exp_tc": np.exp(-dt / p.tau_m), "r_membrane": p.tau_m / p.cm,
             "decay_E": np.exp(-dt / p.tau_syn_E), "decay_I": np.exp(-dt / p.tau_syn_I),
             "init_E": p.tau_syn_E / dt * (1 - np.exp(-dt / p.tau_syn_E)),
             "init_I": p.tau_syn_I / dt * (1 - np.exp(-dt / p.tau_syn_I))}
    for k, ex in exact.items():
        v = der[k][0]
        chip = float(D.from_s1615(v) if der[k].dtype == np.int32 else D.from_u032(v))
        out[k] = {"raw": int(v), "chip": chip, "exact": float(ex), "rel_error": float(abs(chip - ex) / abs(ex))}
    chip_tc = float(D.from_s1615(der["exp_tc"][0]))
    out["effective_tau_m_ms"] = {"raw": 0, "chip": float(-dt / np.log(chip_tc)) if 0 < chip_tc < 1 else float("nan"),
                                 "exact": p.tau_m, "rel_error": float(abs(-dt / np.log(chip_tc) - p.tau_m) / p.tau_m)
                                 if 0 < chip_tc < 1 else float("nan")}
    tref = spec.tau_refrac
    ticks = der["t_refract"].astype(float)
    out["t_refract_ticks"] = {"raw": int(ticks.max()), "chip": float(ticks.max()), "exact": float(tref.max() / dt),
                              "rel_error": float(np.max(np.abs(ticks * dt - tref) / np.where(tref > 0, tref, 1)))}
    return out


def _add_readouts(man, arrays, report, specs, readouts, bias, range_, start, mode):
    readouts = list(readouts)
    bias = np.asarray(bias, dtype=np.float64).reshape(-1)
    span = np.asarray(range_, dtype=np.float64).reshape(-1)
    J = bias.size
    if span.shape != (J,):
        raise ValueError(f"range_ must be shaped ({J},) like bias, got {span.shape}")
    mode = mode or ("monolithic" if len(readouts) == 1 and len(specs) > 1 else "parallel")
    ns = [s.n for s in specs]
    n_in = []
    report["readouts"] = {}
    for k, (coef, icpt) in enumerate(readouts):
        coef = np.atleast_2d(np.asarray(coef, dtype=np.float64))
        icpt = np.atleast_1d(np.asarray(icpt, dtype=np.float64))
        want = sum(ns) if mode == "monolithic" else ns[min(k, len(ns) - 1)]
        if coef.shape != (J, want) or icpt.shape != (J,):
            raise ValueError(f"readouts[{k}] must be (({J}, {want}), ({J},)), got ({coef.shape}, {icpt.shape})")
        q = D.to_s1615(coef, f"readouts[{k}].coef")
        arrays[f"readout{k}.coef"] = q
        arrays[f"readout{k}.intercept"] = D.to_s1615(icpt, f"readouts[{k}].intercept")
        arrays[f"readout{k}.coef_f64"] = coef
        arrays[f"readout{k}.intercept_f64"] = icpt
        err = np.abs(D.from_s1615(q) - coef)
        report["readouts"][f"readout{k}"] = {"coef_n": int(coef.size), "coef_zero": int(((q == 0) & (coef != 0)).sum()),
                                             "coef_max_abs_error": float(err.max()),
                                             "coef_max_abs": float(np.abs(coef).max())}
        n_in.append(int(want))
    arrays["readout.bias"] = D.to_s1615(bias, "bias")
    arrays["readout.range"] = D.to_s1615(span, "range_")
    arrays["readout.bias_f64"] = bias
    arrays["readout.range_f64"] = span
    man["readout"] = {"mode": mode, "n_readouts": len(readouts), "n_outputs": J, "n_inputs": n_in,
                      "filter": {"kind": "membrane low-pass", "tau_ms": 30.0},
                      "start_rad": None if start is None else np.asarray(start, float).tolist(),
                      "output": "bias + (filtered . coef + intercept) * range",
                      "note": "SpiNNaker has no readout: it runs on the host from live spikes (float64 copies "
                              "*_f64 are what the host uses; the s16.15 copies show an on-chip readout's precision)"}


def export(specs: Sequence[LiquidSpec], code: PopulationCode | None, readouts: Sequence[tuple] | None, bias, range_,
           folder: str | Path, **options) -> D.Description:
    """Write the description of ``specs`` + ``code`` + trained ``readouts`` (with ``bias``/``range_``, rad)
    to ``folder`` (manifest.json, arrays, report.json, report.md); returns it re-read by the loader.
    ``options`` go to :func:`describe` (constants, noise_sigma, neurons_per_core, start, mode, ...)."""
    d = describe(specs, code, readouts=readouts, bias=bias, range_=range_, **options)
    d.save(folder)
    return D.load(folder)
