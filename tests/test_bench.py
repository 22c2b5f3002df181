"""make bench's report: the records every row must carry (the numbers are not asserted)."""

import json
import math

import numpy as np
import pytest

from lsmarm import bench


def test_bench_writes_records(tmp_path):
    assert bench.main(["--backends", "native", "--cases", "open_loop_1000,batch_single_1000", "--runs", "1",
                       "--out", str(tmp_path)]) == 0
    recs = json.loads((tmp_path / "bench.json").read_text())
    by = {(r["case"], r["backend"]): r for r in recs}
    for key in [("open_loop_1000", "floor"), ("open_loop_1000", "native"), ("batch_single_1000", "native-1thread"),
                ("batch_single_1000", "native-2thread")]:
        r = by[key]
        assert set(r) >= {"case", "backend", "ms_per_trial", "min", "max", "runs", "floor_ratio"}
        assert r["ms_per_trial"] > 0 and r["min"] <= r["ms_per_trial"] <= r["max"]
    assert by["open_loop_1000", "native"]["floor_ratio"] > 0
    assert by["open_loop_1000", "native"]["target_ms"] == 1.5
    assert by["batch_single_1000", "native-2thread"]["speedup"] > 0
    assert by["batch_single_1000", "native-2thread"]["machine_speedup"] > 0


def _tiny_spec():
    """A 4-neuron liquid with 5 synapses (pre -> post): 0 -> 1, 0 -> 2, 2 -> 3, 3 -> 0, 3 -> 1."""
    from types import SimpleNamespace

    return SimpleNamespace(n=4, pre=np.array([0, 0, 2, 3, 3]), post=np.array([1, 2, 3, 0, 1]),
                           weight=np.array([1.0, -2.0, 3.0, 4.0, 5.0]), inhibitory=np.zeros(4, bool))


class _TinyCode:
    """Two inputs: input 0 projects onto neurons 0, 1, 2; input 1 onto neuron 3."""

    def projection(self, inhibitory):
        from types import SimpleNamespace

        return SimpleNamespace(start=np.array([0, 3, 4]), post=np.array([0, 1, 2, 3]), weight=np.ones(4))


def test_trial_counts_count_every_spike_s_synapses_and_every_input_s_projection():
    spec = _tiny_spec()
    spikes = np.array([[1, 0, 0, 1], [0, 0, 1, 0], [1, 1, 1, 1]], dtype=bool)  # 3 steps
    active = np.array([[0, -1], [1, 1], [-1, -1]])
    c = bench.trial_counts(spec, _TinyCode(), spikes, active, filtered=True, readout_outputs=2, gram_rows=2, targets=3)
    outdeg = {0: 2, 1: 0, 2: 1, 3: 2}
    assert c["deliveries"] == sum(outdeg[i] for k in range(3) for i in range(4) if spikes[k, i]) == 10
    assert c["inputs"] == 3 + 1 + 1  # input 0 once (3 targets), input 1 twice (1 target), silent ones nothing
    assert c["draws"] == c["updates"] == 12
    assert c["macs"] == 3 * 4 * (1 + 2) + 2 * (4 * 5 // 2 + 4 * 3)
    bare = bench.trial_counts(spec, None, spikes, None, filtered=False)
    assert bare["inputs"] == 0 and bare["macs"] == 0 and bare["deliveries"] == 10
    unit = {"draw": 2.0, "update": 1.0, "delivery": 3.0, "input": 0.5, "mac": 0.25}
    assert bench.limit_ms(c, unit) == (12 * 2.0 + 12 * 1.0 + 10 * 3.0 + 5 * 0.5 + c["macs"] * 0.25) / 1e6


def test_unit_update_is_the_numpy_lif_pass_bit_for_bit():
    from lsmarm import _kernel

    rng = np.random.default_rng(1)
    n, steps = 603, 40  # not a multiple of the vector width: the scalar tail runs too
    v0, io = rng.uniform(13, 15, n), rng.uniform(13.5, 14.5, n)
    noise, vr = rng.normal(size=(3, n)), rng.uniform(13.8, 14.5, n)
    leak, gain, th, hold, de, di = 2 / 30, 2 / 30, 15.0, 2, np.exp(-2 / 3), np.exp(-2 / 6)
    seconds, out = _kernel.unit_update(v0, io, noise, vr, steps, leak, gain, th, hold, de, di)
    v, t, ie, ii = v0.copy(), np.zeros(n), np.full(n, 0.5), np.full(n, -0.5)
    spikes = 0
    for k in range(steps):
        nv = v + (io + ie + ii + noise[k % 3] - v * leak) * gain
        held = t > 0
        spike = (nv >= th) & ~held
        spikes += spike.sum()
        v, t = np.where(held | spike, vr, nv), np.where(spike, float(hold), np.maximum(t - 1, 0))
        ie, ii = ie * de, ii * di
    assert spikes > 0 and seconds >= 0
    assert np.array_equal(out, np.stack([v, t, ie, ii]))
    with pytest.raises(ValueError, match="noise must be"):
        _kernel.unit_update(v0, io, noise[:, :5], vr, steps, leak, gain, th, hold, de, di)


def test_unit_deliver_adds_every_listed_spike_s_synapses_in_order():
    from lsmarm import _kernel

    spec = _tiny_spec()
    start, post, weight = bench._csr(spec.pre, spec.post, spec.weight, 4)
    assert list(start) == [0, 2, 2, 3, 5]
    fired = np.array([0, 3, 3, 2, 1])
    seconds, acc = _kernel.unit_deliver(start, post, weight, fired, 4, 3)
    ref = np.zeros(4)
    for _ in range(3):
        for i in fired:
            for j in np.nonzero(spec.pre == i)[0]:
                ref[spec.post[j]] += spec.weight[j]
    assert seconds >= 0 and np.array_equal(acc, ref)
    with pytest.raises(ValueError, match="post must be"):
        _kernel.unit_deliver(start, post, weight, fired, 3, 1)
    with pytest.raises(ValueError, match="spikes must be"):
        _kernel.unit_deliver(start, post, weight, np.array([4]), 4, 1)


def test_unit_stp_is_the_numpy_tsodyks_markram_update_bit_for_bit():
    from lsmarm import _kernel

    spec = _tiny_spec()
    start, post, weight = bench._csr(spec.pre, spec.post, spec.weight, 4)
    U, D, F = np.array([0.5, 0.05, 0.3, 0.2, 0.6]), np.array([1.1, 125.0, 0.7, 3.0, 50.0]), np.array([0.05, 120.0, 2.0, 9.0, 1.0])
    fired, steps = np.array([0, 3, 3, 2, 0, 1, 3]), np.array([0, 0, 1, 1, 2, 2, 9])
    dt, reps = 2.0, 2
    seconds, acc = _kernel.unit_stp(start, post, weight, U, D, F, fired, steps, dt, 4, reps)
    u, x, kl = U.copy(), np.ones(5), np.full(5, -4)
    ref = np.zeros(4)
    for _ in range(reps):
        for i, k in zip(fired, steps):
            for j in np.nonzero(spec.pre == i)[0]:  # in creation order (the CSR order of a pre)
                g = min(max(k - kl[j], 1), 4)
                # math.exp: the C library's exp, as the kernel's std::exp (numpy's may differ in the last bit)
                uj = U[j] + (u[j] - U[j]) * math.exp(-float(g) * dt / F[j])
                xj = 1.0 + (x[j] - 1.0) * math.exp(-float(g) * dt / D[j])
                ref[spec.post[j]] += spec.weight[j] * uj * xj
                x[j], u[j], kl[j] = xj * (1.0 - uj), uj + U[j] * (1.0 - uj), k
    assert seconds >= 0 and np.array_equal(acc, ref)
    with pytest.raises(ValueError, match="D and F must be > 0"):
        _kernel.unit_stp(start, post, weight, U, D, 0 * F, fired, steps, dt, 4, 1)
    with pytest.raises(ValueError, match="spikes and steps"):
        _kernel.unit_stp(start, post, weight, U, D, F, fired, steps[:3], dt, 4, 1)


def test_chapter3_limit_counts_every_delivery_as_an_stp_update():
    ctx = bench.Context()
    counts, rasters = bench.LIMITS["closed_ch3_250"](ctx)
    (spec, spk, act), = rasters
    assert spec.stp and spk.shape == (250, 600) and act.shape == (250, 6)
    assert counts["draws"] == counts["updates"] == 250 * 600
    assert counts["deliveries"] == 0
    assert counts["stp"] == int(spk.sum(0) @ np.bincount(spec.pre, minlength=600)) > 0
    assert counts["inputs"] > 0 and counts["macs"] == 250 * 600 * (1 + 2)
    # the host loop's spikes are the kernel's torque loop's (the same trial, seed 0)
    from lsmarm.backends.protocol import TrialSetup

    spec2, task = ctx.chapter3()
    res = bench._native().closed_loop([spec2], task, [TrialSetup(seed=0)], record_spikes=True)
    assert np.array_equal(np.asarray(res.spikes[0], bool), spk)
    units = bench.unit_fns(ctx, rasters)
    assert bench.STP_UNIT in units and units[bench.STP_UNIT][1] > 0
    unit = {u: 1.0 for u in (*bench.UNITS, bench.STP_UNIT)}
    assert bench.limit_ms(counts, unit) == sum(counts.values()) / 1e6


def test_bench_limit_and_scaling_rows(tmp_path):
    cases = "open_loop_1000,train_trial_1000,scale_open_1200,scale_parallel_1"
    assert bench.main(["--backends", "native", "--cases", cases, "--runs", "1", "--out", str(tmp_path)]) == 0
    recs = json.loads((tmp_path / "bench.json").read_text())
    by = {(r["case"], r["backend"]): r for r in recs}
    neurons_steps = {"open_loop_1000": 600 * 1000, "train_trial_1000": 600 * 1000, "scale_open_1200": 1200 * 1000,
                     "scale_parallel_1": 600 * 2000}
    for case, draws in neurons_steps.items():
        lim, nat = by[case, "limit"], by[case, "native"]
        assert lim["counts"]["draws"] == lim["counts"]["updates"] == draws
        assert lim["counts"]["deliveries"] > 0 and lim["counts"]["inputs"] > 0
        assert set(lim["unit_ns"]) >= set(bench.UNITS) | {"numpy_draw"} and min(lim["unit_ns"].values()) > 0
        assert lim["ms_per_trial"] == bench.limit_ms(lim["counts"], lim["unit_ns"])
        assert nat["limit_ratio"] == nat["ms_per_trial"] / lim["ms_per_trial"]
        assert nat["numpy_draw_ratio"] == nat["ms_per_trial"] / (draws * lim["unit_ns"]["numpy_draw"] / 1e6)
    # the training trial's accumulation: X'X's upper triangle and X'y of 999 rows on top of its filter
    assert by["train_trial_1000", "limit"]["counts"]["macs"] == 600 * 1000 + 999 * (600 * 601 // 2 + 600 * 4)
    assert by["train_trial_1000", "native"]["simulation_ms"] > 0
    # a readout of 4 outputs per neuron and step, and the filter
    assert by["scale_parallel_1", "limit"]["counts"]["macs"] == 600 * 2000 * 5
    meta = recs[0]["meta"]
    assert len(meta["load_average_start"]) == 3 and meta["machine"]["cpu"] and meta["machine"]["isa"]
    assert meta["git_revision"] and meta["kernel"]


def test_ten_liquid_scaling_row_counts_ten_liquids():
    counts, rasters = bench.LIMITS["scale_parallel_10"](bench.Context())
    assert len(rasters) == 10 and counts["draws"] == 10 * 600 * 2000
    assert counts["deliveries"] == sum(int(np.asarray(spk).sum(0) @ np.bincount(s.pre, minlength=s.n))
                                       for s, spk, _ in rasters)


def test_markdown_table_names_the_machine_and_load_of_every_row():
    meta = {"machine": {"cpu": "Some CPU", "isa": "avx2", "load_average": [0.5, 0.4, 0.3]},
            "load_average_start": [1.25, 1.0, 1.0]}
    recs = [{"case": "open_loop_1000", "backend": "native", "ms_per_trial": 3.21, "floor_ratio": 1.5, "limit_ratio": 1.1,
             "numpy_draw_ratio": 0.3, "meta": meta},
            {"case": "batch_single_1000", "backend": "native-2thread", "ms_per_trial": 2.0, "speedup": 1.9, "meta": meta}]
    lines = bench.format_markdown(recs).splitlines()
    assert len(lines) == 4 and all("Some CPU (avx2), load 1.2" in x for x in lines[2:])  # the load at the start
    assert "| 3.21 | 1.5 | 1.1 | 0.3 |" in lines[2] and "2 (speedup 1.90x)" in lines[3]
