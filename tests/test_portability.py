"""The portability study (chapters.portability): the emulator against the float model, the study's
results against those written before it moved onto the experiment layer, and its command line."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from chapters.portability import CHAPTER
from chapters.portability.config import PortabilityConfig
from chapters.portability.experiment import ROWS, RowExperiment, membrane_error
from lsmarm.encoding import baxter_code, normalisation
from lsmarm.liquid import bee_liquid



def test_emulator_tracks_float_spinnaker_semantics():
    """Same inputs, noise and constants: the emulator (c) follows the native float 'spinnaker' semantics
    (b) to quantisation error until the first spike difference, and their rates agree."""
    specs = [bee_liquid([8504, 6373, 6528, 9820, 4728])]
    t = np.arange(1000) * 0.002
    theta = np.stack([0.3 * np.sin(2 * np.pi * t / 2 + p) for p in range(4)], 1)
    bias, span = normalisation(theta)
    m = membrane_error(SimpleNamespace(specs=specs, teacher=theta, bias=bias, span=span), seed=2, steps=300)
    # measured with this code: first difference at tick 106, 0.0181 mV before it, 99.962 % of the raster
    # equal, rates 87.028 / 87.022 Hz; the bounds keep a margin of about one quantum of each
    assert m["first_spike_difference_tick"] is None or m["first_spike_difference_tick"] >= 90
    assert m["max_abs_mV_before_first_difference"] < 0.03
    assert abs(m["rate_b_Hz"] - m["rate_c_Hz"]) < 0.002 * m["rate_b_Hz"]
    assert m["spike_agreement"] > 0.999
    assert baxter_code().n_groups == 4


def test_rows_are_chapter5_experiments_with_the_rows_semantics():
    cfg = PortabilityConfig(quick=True)
    row = RowExperiment("b", cfg)
    assert row.config.train_trials == 10 and row.config.test_trials == 4
    assert PortabilityConfig(trials=150).test_trials == 150
    assert {s.semantics for s in row.shapes["square"].specs} == {ROWS["b"]["semantics"]}
    assert row.store_name().startswith("spinnaker-study-b-quick-")
    assert [c.name for c in row.test_conditions()] == ["square-parallel"]
    assert RowExperiment("d", cfg, tests=False).test_conditions() == []
    # paired rows: one seed key for every row; the stores differ
    assert RowExperiment("c", cfg).seed_key == row.seed_key == "spinnaker-study"
    assert RowExperiment("c-lat3", cfg).options() == {"host_latency": 3, "packet_loss": 0.0}
    assert RowExperiment("c-loss", cfg).options()["packet_loss"] == cfg.packet_loss
    assert RowExperiment("b", cfg).options() == {}
    with pytest.raises(ValueError, match="row 'c' uses row 'b'"):
        PortabilityConfig(rows=("c",))
    with pytest.raises(ValueError, match="row="):
        RowExperiment("z", cfg)


def test_paired_rows_run_on_the_same_noise():
    """Rows (b) and (c) give a trial the same supplied noise arrays (the emulator's PCG64 currents), (c-chip)
    the chip's; the float row gets them too."""
    from lsmarm.experiment import Condition, child_seeds
    from spinnaker.emulator import trial_noise

    cfg = PortabilityConfig(quick=True)
    rows = {r: RowExperiment(r, cfg, given={}) for r in ("b-chip", "c-chip", "c")}
    cond = Condition(shape="square", mode="parallel")
    for exp in rows.values():  # readouts are not needed to build the trial's noise
        exp.readouts = {Condition("train", shape="square", liquid=k): _zero_readout() for k in range(5)}
    ens = {r: e.ensemble(cond, 0, 1234) for r, e in rows.items()}
    assert all(np.array_equal(x, y) for x, y in zip(ens["b-chip"].noise, ens["c-chip"].noise))
    s0 = child_seeds(1234, 5)[0]
    assert np.array_equal(ens["c"].noise[0][:50], trial_noise(s0, 50, 600, 1.0))
    assert np.array_equal(ens["c-chip"].noise[0][:50], trial_noise(s0, 50, 600, 1.0, "chip"))
    assert ens["c"].backend == "spinnaker" and ens["b-chip"].backend == "native"


def _zero_readout():
    from lsmarm.experiment import Readout

    return Readout(np.zeros((4, 600)), np.zeros(4))


def test_quick_study_is_paired_and_decides(tmp_path, capsys):
    """``python -m chapters.portability --quick`` on rows b, c, c-lat1: the rows' trials have the same seeds,
    the report carries an equivalence verdict per pair, the divergence and the resource table."""
    assert CHAPTER.main(["--quick", "--rows", "b", "c", "c-lat1", "--out", str(tmp_path / "r"), "--figures",
                         str(tmp_path / "f"), "--workers", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "DTW (c) / (b)" in out and "equivalent within +-10 %" in out
    seeds = {}
    for m in (tmp_path / "r").glob("*/manifest.json"):
        man = json.loads(m.read_text())
        seeds[man["experiment"]] = man["seeds"]["square-parallel"]
    assert len(seeds) == 3 and len({json.dumps(v, sort_keys=True) for v in seeds.values()}) == 1
    report = json.loads((tmp_path / "f" / "report.json").read_text())
    assert set(report["dtw"]) == {"b", "c", "c-lat1"} and report["quick"] is True
    verdicts = [r["verdict"] for r in report["rows"]]
    assert len(verdicts) == 2 and all("equivalent within +-10 %" in v for v in verdicts)
    assert all("divergence" in r["extra"] for r in report["rows"])
    res = json.loads((tmp_path / "f" / "resources.json").read_text())
    assert res["totals"]["cores"] == 5 * 3 + 5 * 3  # per liquid: 600 neurons on 3 cores, 600 input sources on 3
    md = (tmp_path / "f" / "report.md").read_text()
    assert "## Divergence" in md and "## Resources of the square controller" in md


def test_export_replay_is_the_recorded_trial_spike_for_spike(tmp_path):
    """``make export``'s folder: the replay script's data (its input spike times and per-core noise seeds),
    run open loop on the emulator with the chip's noise, gives the recorded closed-loop trial's spikes."""
    from lsmarm import backends
    from lsmarm.backends import TrialSetup
    from lsmarm.experiment import Condition
    from chapters.portability.export import export_outputs

    exp = RowExperiment("d", PortabilityConfig(quick=True), tests=False)
    rng = np.random.default_rng(3)
    readouts = {Condition("train", shape="square", liquid=k): _zero_readout() for k in range(5)}
    for r in readouts.values():
        r.coef = rng.normal(0, 0.01, r.coef.shape)
        r.intercept = np.full(4, 0.5)
    export_outputs(SimpleNamespace(experiment=exp, readouts=readouts), tmp_path)
    data, rec = np.load(tmp_path / "pynn_network.npz"), np.load(tmp_path / "recorded_spikes.npz")
    seeds = json.loads((tmp_path / "manifest.json").read_text())["meta"]["trial_seeds"]
    for k in (0, 4):
        b = backends.get("spinnaker")(exp.shapes["square"].specs[k], exp.code, noise="chip")
        b.reset(TrialSetup(seed=seeds[k]))
        assert b.noise_seeds() == [tuple(x) for x in data[f"liquid{k}.noise_seeds"].tolist()]
        act = np.full((2000, 4), -1)
        start, times = data[f"input{k}.start"], data[f"input{k}.times"]
        for u in range(len(start) - 1):
            for t in times[start[u]:start[u + 1]]:
                act[int(round(t / 2.0)), u // exp.code.group_size] = u
        assert np.array_equal(b.run(act).spikes, rec[f"liquid{k}"])
    res = json.loads((tmp_path / "resources.json").read_text())
    assert 0 < res["totals"]["max_budget_fraction"] < 1 and (tmp_path / "pynn_live.py").exists()


def test_robustness_rows_pair_the_chapters_conditions():
    """Chapters 6 / 7 on the emulator: one equivalence row per condition, and the claims computed from the
    paired costs (synthetic results: the emulator's costs are the float's x 1.01, so every claim holds)."""
    from lsmarm.experiment import Condition
    from chapters.portability import robustness

    def fake(scale):
        tests = {}
        for system, base in (("modular", 30.0), ("monolithic", 20.0)):
            for level in robustness.CH6_LEVELS:
                c = Condition(shape="square", mode=system, level=level)
                x = base * level + np.arange(30.0)
                tests[c] = {t: {"dtw": np.float64(x[t] * scale)} for t in range(30)}
        return SimpleNamespace(tests=tests)

    parts = {"ch6": {"native": fake(1.0), "spinnaker": fake(1.01)}}
    rows, table = robustness.rows(parts)
    eq = [r for r in rows if r.kind == "comparison"]
    claims = [r for r in rows if r.kind == "claim"]
    assert len(eq) == 6 and all(r.verdict.startswith("equivalent") for r in eq)
    assert len(claims) == 3 + 2 and all(r.verdict == "holds" for r in claims)
    assert "square-modular-1.5" in table
    cfgs = robustness.chapter_configs(0)
    assert cfgs["ch6"]["spinnaker"].levels == (1.0, 1.5, 2.0) and cfgs["ch7"]["spinnaker"].backend == "spinnaker"
