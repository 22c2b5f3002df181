"""Chapter 7: configuration and command line, the author's truncation rule, the damage redrawn per trial
from its seed, the column modes, the tables' convention and verdicts, the claims' tests on the thesis's own
tables, a tiny end-to-end run on chapter 6's readouts, and the author's readouts at a reduced count."""

import json
from dataclasses import replace

import numpy as np
import pytest

from chapters.ch7 import CHAPTER, experiment, outputs, report
from chapters.ch7.config import (DEMO, EXPERIMENTS, INTACT, THESIS, THESIS_LEVELS, THESIS_RESULTS, Ch7Config)
from chapters.reporting import compare
from lsmarm import backends
from lsmarm.backends import TrialSetup
from lsmarm.experiment import Condition
from lsmarm.liquid import drop_synapses
from lsmarm.runner import child_seeds, trial_seed

main = CHAPTER.main
TINY = dict(train_trials=2, train_steps=200, test_trials=3, steps=40, connections_levels=(1, 50),
            neurons_levels=(6,), column_levels=(300,), columns_levels=(1, 4))


@pytest.fixture(scope="module")
def tiny_experiment():
    """A chapter-7 experiment of a tiny configuration (prepared, nothing run), with stand-in readouts."""
    exp = experiment.Ch7Experiment(Ch7Config(**TINY))
    rng = np.random.default_rng(7)
    from lsmarm.experiment import Readout

    exp.readouts = {c: Readout(rng.normal(0, 1e-4, (4, 3000 if c.mode == "monolithic" else 600)), np.zeros(4))
                    for c in exp.training_conditions()}
    return exp


def test_thesis_config_is_the_thesis():
    assert (THESIS.test_trials, THESIS.steps, THESIS.noise_level, THESIS.noise_sigma, THESIS.connection_rule) == \
        (100, 2000, 1.0, 1.0, "truncate")
    assert THESIS.systems == ("modular", "monolithic") and THESIS.experiments == EXPERIMENTS
    for e in EXPERIMENTS:
        assert THESIS.levels(e) == THESIS_LEVELS[e] == tuple(sorted(THESIS_RESULTS["tables"][e]))
    assert THESIS.levels("neurons") == tuple(range(6, 61, 6)) and THESIS.levels("column") == tuple(range(30, 301, 30))
    assert 2 * THESIS.n_levels * THESIS.test_trials == THESIS_RESULTS["runs"] == 6600
    # the training fields are chapter 6's thesis values, so the readouts are chapter 6's
    from chapters.ch6.config import THESIS as CH6

    assert experiment.ch6_config(THESIS) == CH6
    # Table 7.3 as typed from the thesis equals the author's notebook print rounded to four decimals
    for lv, (t, p) in THESIS_RESULTS["table_7_3_notebook"].items():
        assert THESIS_RESULTS["tables"]["column"][lv] == (round(t, 4), round(p, 4))
    assert DEMO.test_trials == 20


@pytest.mark.parametrize("kw, msg", [
    ({"connections_levels": (0, 5)}, r"connections_levels=\[0, 5\] has 0 out of range; allowed \(0, 100\]"),
    ({"connections_levels": (5, 150)}, "has 150 out of range"),
    ({"neurons_levels": (6, 6.5)}, "must be whole numbers; 6.5 is not"),
    ({"neurons_levels": (0,)}, r"has 0 out of range; allowed \[1, 600\]"),
    ({"column_levels": (601,)}, "has 601 out of range"),
    ({"columns_levels": (5,)}, r"has 5 out of range; allowed \[1, 4\]"),
    ({"columns_levels": ("two",)}, "must be numbers; 'two' is not"),
    ({"connections_levels": ("5", 5.0)}, "repeats a level"),
    ({"experiments": ("axons",)}, "unknown experiments"),
    ({"connection_rule": "ceil"}, "connection_rule='ceil'"),
    ({"test_trials": 1}, "test_trials=1"),
    ({"error_bars": "std"}, "error_bars='std'"),
])
def test_bad_config_is_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Ch7Config(**kw)


def test_levels_from_the_command_line_are_numbers():
    c = Ch7Config(connections_levels=("2.5", "1"), neurons_levels=("12", "6"))
    assert c.connections_levels == (1.0, 2.5) and c.neurons_levels == (6, 12)
    assert c.to_dict()["connections_levels"] == [1.0, 2.5]


def test_cli_refuses_bad_values_and_help_is_generated(capsys, tmp_path):
    out = tmp_path / "r"
    assert main(["--trials", "0", "--quiet", "--out", str(out)]) == 2
    assert "test_trials=0 is out of range" in capsys.readouterr().err
    assert main(["--columns-levels", "5", "--out", str(out)]) == 2
    assert "columns_levels=['5'] has '5' out of range; allowed [1, 4]" in capsys.readouterr().err
    assert main(["--experiments", "columns", "axons", "--out", str(out)]) == 2
    assert "unknown experiments ['axons']" in capsys.readouterr().err
    assert not out.exists()  # nothing was started
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name, default, p in Ch7Config.params():
        assert (p.flag or "--" + name.replace("_", "-")) in text
        assert p.help in text
    assert "--demo" in text and "--seeds" in text and "--readouts" in text


# --------------------------------------------------------------------------------------------------
# damage


def test_truncation_rule():
    """The author removes int(n x fraction) of each list (IJCNN2017-2, Decimated_Internal_Connections cell
    20); the library's drop_synapses rounds. Hand values from the square liquids' lists (913 E-pre and 255
    I-pre synapses in liquid 0)."""
    assert [experiment.removed_count(913, f) for f in (0.01, 0.025, 0.05, 0.075, 0.1)] == [9, 22, 45, 68, 91]
    assert [experiment.removed_count(255, f) for f in (0.01, 0.025, 0.05, 0.075, 0.1)] == [2, 6, 12, 19, 25]
    assert [experiment.removed_count(255, f, "round") for f in (0.01, 0.025, 0.05, 0.075, 0.1)] == [3, 6, 13, 19, 26]
    assert experiment.removed_count(913, 1.0) == 913 and experiment.removed_count(913, 0.0) == 0
    # the config's percentages give the author's literal fractions exactly
    for pct, lit in zip(THESIS_LEVELS["connections"], (0.01, 0.025, 0.05, 0.075, 0.1, 0.25, 0.5, 0.75, 1.0)):
        assert pct / 100.0 == lit
    with pytest.raises(ValueError, match="rule='ceil'"):
        experiment.removed_count(10, 0.5, "ceil")
    with pytest.raises(ValueError, match="fraction=1.5"):
        experiment.removed_count(10, 1.5)


def test_truncated_mask_on_the_library_masks(tiny_experiment):
    spec = tiny_experiment.setup.specs[0]
    from_inh = spec.inhibitory[spec.pre]
    nE, nI = int((~from_inh).sum()), int(from_inh.sum())
    assert (nE, nI) == (913, 255)
    m = experiment.truncated_synapse_mask(spec, 0.01, np.random.default_rng(1))
    assert int((~m & ~from_inh).sum()) == 9 and int((~m & from_inh).sum()) == 2
    # "round" is exactly the library's drop_synapses (3 I-pre synapses at 1 %)
    a = experiment.synapse_damage([spec], 0.01, np.random.default_rng(2), "round")[0].synapse_alive
    assert np.array_equal(a, drop_synapses(spec, 0.01, np.random.default_rng(2)))
    assert int((~a & from_inh).sum()) == 3
    # 100 % removes every synapse, 0 % none
    assert not experiment.truncated_synapse_mask(spec, 1.0, np.random.default_rng(3)).any()
    assert experiment.truncated_synapse_mask(spec, 0.0, np.random.default_rng(3)).all()


def test_damage_is_redrawn_per_trial_from_its_seed(tiny_experiment):
    exp = tiny_experiment
    cond = experiment.damage_condition("neurons", "modular", 6)
    seeds = [trial_seed("ch7", cond.name, t) for t in range(3)]
    masks = [np.stack([d.neuron_alive for d in exp.ensemble(cond, t, s).damage]) for t, s in enumerate(seeds)]
    again = np.stack([d.neuron_alive for d in exp.ensemble(cond, 1, seeds[1]).damage])
    assert np.array_equal(masks[1], again)  # reproducible from the trial's seed
    assert not np.array_equal(masks[0], masks[1]) and not np.array_equal(masks[1], masks[2])  # redrawn per trial
    assert all(((~m).sum(axis=1) == 6).all() for m in masks)  # 6 per column
    # the damage's generator is the seed's sixth child: the five liquids' network seeds are the first five
    s = seeds[0]
    assert child_seeds(s, 6)[:5] == child_seeds(s, 5)
    a = experiment.damage_rng(s).integers(0, 2 ** 32, 4)
    assert np.array_equal(a, np.random.default_rng(child_seeds(s, 6)[5]).integers(0, 2 ** 32, 4))
    # other experiments: what each ensemble gets
    c1 = exp.ensemble(experiment.damage_condition("column", "monolithic", 300), 0, 11)
    hit = [d.neuron_alive is not None for d in c1.damage]
    assert sum(hit) == 1 and (~c1.damage[hit.index(True)].neuron_alive).sum() == 300
    assert c1.task.mode == "monolithic" and c1.task.column_alive is None and len(c1.task.readouts) == 1
    c2 = exp.ensemble(experiment.damage_condition("columns", "modular", 4), 0, 12)
    assert c2.damage is None and c2.task.column_alive.sum() == 1 and len(c2.task.readouts) == 5
    c3 = exp.ensemble(experiment.damage_condition("connections", "modular", 1), 0, 13)
    removed = [int((~d.synapse_alive).sum()) for d in c3.damage]
    want = [experiment.removed_count(int((~sp.inhibitory[sp.pre]).sum()), 0.01) +
            experiment.removed_count(int(sp.inhibitory[sp.pre].sum()), 0.01) for sp in exp.setup.specs]
    assert removed == want
    c4 = exp.ensemble(experiment.intact_condition("modular"), 0, 14)
    assert c4.damage is None and c4.task.column_alive is None and c4.noise_sigma == 1.0
    # what a trial records about its damage
    assert exp._drawn[0] == "square-modular-decimated-intact-0"
    info = experiment.draw_damage("columns", 2, exp.setup.specs, np.random.default_rng(5)).info
    assert info["column_alive"].sum() == 3 and not info["neurons_killed"].any() and not info["synapses_removed"].any()
    with pytest.raises(ValueError, match="experiment='axons'"):
        experiment.draw_damage("axons", 1, exp.setup.specs, np.random.default_rng(5))


def test_column_modes(tiny_experiment):
    """Whole columns removed: Modular averages the survivors (the closed loop of the survivors alone),
    Monolithic keeps its weights with the dead blocks silent (the same as zeroing those 600-weight blocks;
    the author simulated the survivors only, DATA-TESTER-Monolithic-Decimated_Columns cells 26 and 29)."""
    exp = tiny_experiment
    specs = exp.setup.specs
    alive = np.array([True, False, True, True, False])
    seed = 99
    setups = [TrialSetup(seed=s, noise_sigma=1.0) for s in child_seeds(seed, 5)]
    be = backends.get("native")
    ens = exp.ensemble(experiment.damage_condition("columns", "modular", 2), 0, seed)
    ens.task.column_alive = alive
    full = be.closed_loop(specs, ens.task, setups, threads=1).command
    keep = [k for k in range(5) if alive[k]]
    alone = replace(ens.task, readouts=[ens.task.readouts[k] for k in keep], column_alive=None)
    part = be.closed_loop([specs[k] for k in keep], alone, [setups[k] for k in keep], threads=1).command
    assert np.allclose(full, part, rtol=0, atol=1e-12) and np.abs(full - part).max() < 1e-12
    mono = exp.ensemble(experiment.damage_condition("columns", "monolithic", 2), 0, seed)
    mono.task.column_alive = alive
    dead = be.closed_loop(specs, mono.task, setups, threads=1).command
    coef, icpt = mono.task.readouts[0]
    zeroed = coef.reshape(4, 5, 600).copy()
    zeroed[:, ~alive] = 0.0
    silent = replace(mono.task, readouts=[(zeroed.reshape(4, 3000), icpt)], column_alive=None)
    assert np.abs(be.closed_loop(specs, silent, setups, threads=1).command - dead).max() < 1e-12
    only = replace(mono.task, readouts=[(zeroed[:, alive].reshape(4, -1), icpt)], mode="monolithic", column_alive=None)
    survivors = be.closed_loop([specs[k] for k in keep], only, [setups[k] for k in keep], threads=1).command
    assert np.abs(survivors - dead).max() < 1e-12


# --------------------------------------------------------------------------------------------------
# tables and claims


def test_table_verdict():
    v = report.same_sign_and_significance
    assert v(2.0, 0.04, 1.975, 0.0497)[0].startswith("reproduced")
    assert v(-0.3, 0.7, -0.1803, 0.8571)[0].startswith("reproduced")
    assert v(0.3, 0.7, -0.1803, 0.8571)[0] == "not reproduced (the other sign)"
    assert v(2.0, 0.06, 1.975, 0.0497)[0] == \
        "not reproduced (ours not significant, the thesis's significant)"
    assert v(-3.0, 0.001, 0.0574, 0.9543)[0] == \
        "not reproduced (the other sign; ours significant, the thesis's not)"
    assert v(float("nan"), 0.5, 1.0, 0.5)[0] == "n/a (undefined)"
    assert report.tp_text(-7.5188, 1e-12) == "t = -7.5188, p = 0.0000 (1.0e-12)"
    assert report.tp_text(1.975, 0.0497) == "t = 1.9750, p = 0.0497"


def test_welch_follows_the_thesis_convention():
    """ttest_ind(Monolithic, Modular): a Monolithic with higher costs gives t > 0 (Modular better)."""
    from scipy import stats

    rng = np.random.default_rng(3)
    mono, mod = rng.normal(40, 5, 100), rng.normal(30, 5, 100)
    lv = lambda s, x: experiment.Level("neurons", s, 6.0, x, np.ones((100, 5), bool), np.zeros((100, 5)),  # noqa: E731
                                       np.zeros((100, 5, 2)))
    a = {"by": {("neurons", "monolithic", 6.0): lv("monolithic", mono),
                ("neurons", "modular", 6.0): lv("modular", mod)}, "intact": {}}
    c = experiment.welch(a, "neurons", 6)
    w = stats.ttest_ind(mono, mod, equal_var=False)
    assert c.t == pytest.approx(w.statistic) and c.t > 0 and c.p_welch == pytest.approx(w.pvalue)
    assert c.diff == pytest.approx(mono.mean() - mod.mean())
    assert c == compare(mono, mod)


def test_claim_tests_hold_on_the_thesis_tables_and_can_fail():
    """Every claim's test says what the thesis says when applied to its own Tables 7.1-7.4, and fails on
    tables that contradict it."""
    tc, tn, tcol, tcols = (report.thesis_tps(e) for e in ("connections", "neurons", "column", "columns"))
    low, high = [1.0, 2.5], [a for a in tc if a >= 5]
    assert report.better_at_every(tc, low)[1]
    assert report.better_at_none(tc, high)[1]
    assert report.better_at_every(tc, (25, 75, 100), report.monolithic_better)[1]
    assert not report.better_at_every(tc, (50,), report.monolithic_better)[1]
    assert report.better_at_every(tn, (6, 12))[1]
    assert report.no_difference_at(tn, [a for a in tn if a >= 18])[1]
    value, holds = report.thresholds(tc, tn)
    assert holds and value == {"connections (%)": "5", "neurons per column": "18 (3 %)"}
    assert report.better_at_every(tcol, (30, 60, 90, 120, 150))[1]
    assert not report.better_at_every(tcol, (180,))[1]  # p 0.0894: "about" 150
    assert report.better_at_every(tcols, (1, 2, 3, 4))[1]
    assert report.t_within(tcols, (1, 2, 3, 4), 21.9195, 38.705)[1]
    # contradicting tables
    flipped = {k: (-t, p) for k, (t, p) in tc.items()}
    assert not report.better_at_every(flipped, low)[1] and report.better_at_none(flipped, low)[1]
    assert not report.thresholds(flipped, tn)[1]
    assert not report.no_difference_at({18.0: (3.0, 0.003)}, (18,))[1]
    assert report.better_at_every(tc, (33.0,)) == (None, None)  # a level that did not run: n/a, never a verdict
    assert report.first_level_without_advantage({1.0: (3.0, 0.01), 2.0: (2.0, 0.02)}) is None


def test_error_bars():
    x = np.array([1.0, 2.0, 3.0, 6.0])
    assert experiment.error_bar(x, "sem", 9) == pytest.approx(x.std(ddof=1) / 2.0)
    assert experiment.error_bar(x, "author", 9) == pytest.approx(x.std() / 3.0)  # std (ddof 0) / sqrt(9 levels)
    with pytest.raises(ValueError, match="rule='std'"):
        experiment.error_bar(x, "std", 9)


# --------------------------------------------------------------------------------------------------
# runs


def test_tiny_run_end_to_end(tmp_path):
    cfg = Ch7Config(**TINY)
    res = experiment.run(cfg, out=tmp_path / "r", workers=1, progress=False)
    # the readouts are chapter 6's, trained in chapter 6's own result folder with chapter 6's seed key
    from chapters.ch6.experiment import experiment_name as ch6_name

    ch6 = res.parts["ch6"]
    assert ch6.store.folder.name == ch6_name(experiment.ch6_config(cfg))
    assert ch6.store.folder.parent == tmp_path / "r" and not ch6.tests
    assert [c.name for c in res.readouts] == [f"train-square-modular-L{k}" for k in range(5)] + \
        ["train-square-monolithic"]
    mono = res.readout(mode="monolithic")
    assert mono.coef.shape == (4, 3000) and mono.fit["n_rows"] == 2 * 199
    names = [c.name for c in res.tests]
    assert names[:3] == ["square-modular-decimated-intact-0", "square-modular-decimated-connections-1",
                         "square-modular-decimated-connections-50"]
    assert len(names) == 2 * (1 + 2 + 1 + 1 + 2)
    assert res.store.manifest["seeds"][names[0]]["0"] == trial_seed("ch7", names[0], 0)
    a = experiment.analyse(res)
    lv = a["by"][("connections", "modular", 50.0)]
    assert lv.n == 3 and lv.xy is None and (lv.synapses_removed.sum(axis=(1, 2)) > 2800).all()
    assert a["by"][("column", "monolithic", 300.0)].xy.shape == (3, 41, 2)
    assert (a["by"][("column", "monolithic", 300.0)].neurons_killed.sum(axis=1) == 300).all()
    assert a["intact"]["modular"].xy.shape == (3, 41, 2) and not a["intact"]["modular"].neurons_killed.any()
    assert (a["by"][("columns", "modular", 4.0)].column_alive.sum(axis=1) == 1).all()
    out = outputs.outputs(res, tmp_path / "fig", figures=True)
    names = {p.name for p in out.files}
    for stem in ("fig7_3_connections", "fig7_4_neurons", "fig7_5_single_column", "fig7_6_single_column_shapes",
                 "fig7_7_columns"):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names
    rows = json.loads((tmp_path / "fig" / "report.json").read_text())["rows"]
    q = {r["quantity"]: r for r in rows}
    r = q["Table 7.1, 1 % of connections: Welch t and p, Monolithic against Modular"]
    assert r["thesis"] == "t = 1.9750, p = 0.0497" and r["extra"]["thesis_t"] == 1.975
    assert r["extra"]["t"] == pytest.approx(experiment.welch(a, "connections", 1.0).t)
    assert r["verdict"].startswith(("reproduced", "not reproduced"))
    assert q["columns: Modular winning every column scenario"]["verdict"] == "n/a (undefined)"  # 2 of 4 levels ran
    assert all(r["verdict"] for r in rows)
    # resuming: nothing new, the same numbers; chapter 6's readouts are loaded, not trained again
    batches = dict(ch6.store.manifest["batches"])
    res2 = experiment.run(cfg, out=tmp_path / "r", workers=1, progress=False)
    assert np.array_equal(experiment.analyse(res2)["by"][("neurons", "monolithic", 6.0)].dtw,
                          a["by"][("neurons", "monolithic", 6.0)].dtw)
    assert res2.parts["ch6"].store.manifest["batches"] == batches
    # chapter 6's training, redone from chapter 6's seed key and condition name, gives the same readout bit for bit
    from lsmarm.experiment import fit_readout

    cond = Condition("train", shape="square", mode="modular", liquid=3)
    again = fit_readout(res.experiment.source.training(cond), trial_seed("ch6", cond.name, 0, cfg.seed))
    assert np.array_equal(again["coef"], res.readouts[cond].coef)
    assert np.array_equal(again["intercept"], res.readouts[cond].intercept)


def test_author_readouts_reduced_run(tmp_path, author_data):
    """The author's ICONIP2016 readouts (byte-identical to IJCNN2017-2's chapter-7 files) on our liquids,
    8 trials per condition: intact, and one whole column removed."""
    from lsmarm.thesis_data import load_iconip

    cfg = Ch7Config(readouts="author", test_trials=8, experiments=("columns",), columns_levels=(1,))
    res = experiment.run(cfg, out=tmp_path, workers=1, progress=False, author_data=author_data)
    iconip = load_iconip(author_data)
    assert np.array_equal(res.readout(mode="monolithic").coef, iconip["monolithic"][0])
    assert np.array_equal(res.readout(mode="modular", liquid=2).coef, iconip["modular"][2][0])
    assert "ch6" not in res.parts and not res.readout(mode="monolithic").fit
    assert np.array_equal(res.experiment.start_joints(), np.array(
        [-0.5988172292709351, -0.6402817368507385, 2.042017936706543, 0.20936454832553864]))
    a = experiment.analyse(res)
    m = {(k[0], k[1]): float(v.dtw.mean()) for k, v in a["by"].items()}
    m.update({(INTACT, s): float(v.dtw.mean()) for s, v in a["intact"].items()})
    # measured with this code (8 trials each): intact Modular 37.40 m (one trial stuck at 119.7 m), Monolithic
    # 34.64 m (one at 118.2 m); one column removed: Modular 25.01 m (none failing), Monolithic 136.72 m (all 8
    # failing: its readout loses a fifth of its input). The kernel gives the same bits on every instruction set
    # and no BLAS runs in the loop, so the +-0.5 m margin only absorbs libm's exp.
    want = {(INTACT, "modular"): 37.40, (INTACT, "monolithic"): 34.64, ("columns", "modular"): 25.01,
            ("columns", "monolithic"): 136.72}
    for k, v in want.items():
        assert v - 0.5 < m[k] < v + 0.5, (k, m[k])
    assert a["by"][("columns", "monolithic", 1.0)].failed.sum() == 8
    assert a["by"][("columns", "modular", 1.0)].failed.sum() == 0


def test_folders_and_result_names():
    assert str(outputs.folder(THESIS, "thesis")) == "figures/ch7"
    assert str(outputs.folder(DEMO, "demo")) == "figures/ch7/demo"
    assert str(outputs.folder(THESIS.replace(readouts="author"), "thesis")) == "figures/ch7/author-readouts"
    assert str(outputs.folder(THESIS.replace(error_bars="author"), "thesis")) == "figures/ch7/error-bars-author"
    assert str(outputs.folder(THESIS.replace(seed=3), "thesis")) == "figures/ch7/seed-3"
    # a figure-only field does not change the result folder; a damage rule does
    a = experiment.experiment_name(THESIS)
    assert a == experiment.experiment_name(THESIS.replace(error_bars="author"))
    assert a != experiment.experiment_name(THESIS.replace(connection_rule="round"))
    assert "error_bars" not in THESIS.results_dict()


def test_chapter_composes_the_library():
    """The layering contract's chapter rule (tests/test_layering.py) for this package too."""
    from tests.test_layering import test_chapters_have_no_argument_parsing_or_training_loop

    test_chapters_have_no_argument_parsing_or_training_loop("chapters.ch7")
