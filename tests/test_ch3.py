"""Chapter 3 (the torque-controlled 2-DOF arm): configuration, the library pieces it composes, a reduced run
on the experiment layer (its records recomputed from what is stored, its determinism) and the report's
rows."""

import math

import numpy as np
import pytest

from chapters.ch3 import config as C
from chapters.ch3 import experiment as E


def test_sets_are_tables_3_1_and_3_2():
    assert C.GROUP1 == tuple("ABCDEFGHI") and C.GROUP2 == tuple("JKLM")
    s = C.SETS
    assert s["A"].scale == 0.01 and s["B"].scale == 0.1 and s["C"].scale == 1.0
    assert not s["D"].stp and not s["I"].stp and all(s[k].stp for k in "ABCEFGHJKLM")
    assert s["E"].delay_ms == 2000 and s["F"].delay_ms == 0 and s["B"].delay_ms == 200
    assert s["G"].noisy == (2, 3, 4, 5) and s["H"].noisy == tuple(range(6)) and s["B"].noisy == (4, 5)
    assert (s["J"].mt_ms, s["J"].delay_ms) == (1000, 200) and (s["M"].mt_ms, s["M"].delay_ms) == (2000, 800)
    assert E.delay_steps("B") == 100 and E.delay_steps("M") == 400


@pytest.mark.parametrize("change, word", [({"noise_levels": (2.0, 1.0)}, "noise_levels"),
                                          ({"kill_levels": (0, 700)}, "kill_levels"),
                                          ({"sets": ("B", "Z")}, "sets"), ({"train_trials": 0}, "train_trials"),
                                          ({"refractory": "none"}, "refractory"), ({"e_scale": 0.5}, "e_scale")])
def test_bad_config_names_the_field(change, word):
    with pytest.raises(ValueError, match=word):
        C.Ch3Config(**change)


def test_config_from_the_command_line():
    from chapters.ch3 import CHAPTER

    _, cfg = CHAPTER.config_from(CHAPTER.parser().parse_args(["--noise-levels", "1", "2", "--kill-levels", "0", "6"]))
    assert cfg.noise_levels == (1.0, 2.0) and cfg.kill_levels == (0, 6)


def test_generalisation_targets_rotate_the_end_about_the_start():
    from lsmarm.robots.planar2dof import rotated_end
    from lsmarm.tasks import ARM_LINES

    for n, (a, b) in ARM_LINES.items():
        a, b = np.array(a), np.array(b)
        for sg in (1, -1):
            e = rotated_end(n, sg * math.pi / 16)
            assert np.isclose(np.linalg.norm(e - a), np.linalg.norm(b - a))
            ang = math.atan2(*(e - a)[::-1]) - math.atan2(*(b - a)[::-1])
            assert np.isclose((ang + math.pi) % (2 * math.pi) - math.pi, sg * math.pi / 16)


def test_training_values_follow_the_authors_step_order():
    from lsmarm.robots.planar2dof import reach_training_values, teacher

    t = teacher(1, 500.0)
    v = reach_training_values(t, 100)
    assert v.shape == (251, 6)
    assert np.all(np.isnan(v[:100, 2:4])) and np.array_equal(v[100:250, 2:4], t.q[:150])
    assert np.array_equal(v[:250, 4:6], t.tau)  # the step's own torque (the author's input_spikes_tau[k])
    assert np.all(np.isnan(v[250])) and np.array_equal(v[:250, 0:2], np.tile(t.xy[-1], (250, 1)))


SMALL = C.Ch3Config(sets=("A", "B", "J"), train_trials=2, test_trials=E.RASTER_TRIALS + 1, noise_levels=(1.0, 10.0), kill_levels=(0, 60),
                    readout_kill=(0, 60), readout_trials=2, generalisation_trials=0, group2_trials=2)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch3")
    return E.Ch3Experiment(SMALL).run(out, workers=2, progress=False)


def test_small_run_records_are_what_they_say(small_run):
    from lsmarm.metrics import dtw, error_distance, nce

    r = small_run
    exp = r.experiment
    assert len(r.readouts) == 3
    for c, ro in r.readouts.items():
        assert ro.fit["n_rows"] == 2 * 4 * (int(C.SETS[c.mode].mt_ms / 2) + 1)  # 250 (500) steps + a silent one
    for c, recs in r.tests.items():
        tch = exp.teacher_of(c)
        T = len(tch.q)
        for rec in recs.values():
            assert rec["trace"].shape == (T, 5) and rec["scores"].shape == (2,)
            hand = rec["trace"][:, :2]
            assert rec["scores"][0] == nce(tch.xy, hand) and rec["scores"][1] == dtw(tch.xy, hand)
            np.testing.assert_allclose(hand[0], tch.xy[0], atol=1e-12)  # the step-0 torque never drives the arm
    B = E.field(r, "hand", shape="line3", mode="B", noise=1.0, kill=0)
    want = np.array([error_distance(exp.teachers[500.0][3].xy, b) for b in B])
    np.testing.assert_allclose(E.analyse(r)["group1"]["B"]["intact"][3]["err"], want, rtol=1e-15, atol=0)
    a = E.analyse(r)
    assert set(a["group1"]) == {"A", "B"} and set(a["group2"]) == {"J"} and set(a["readout"]) == {0, 60}
    assert a["group1"]["B"]["cells"][(10.0, 60)]["all"].shape == (4 * SMALL.test_trials,)
    assert a["rasters"][1].shape == (E.RASTER_TRIALS, 250, 600)  # stored for the first trials only


def test_a_trial_is_a_pure_function_of_config_and_seed(small_run):
    """A stored trial recomputed from its seed gives the same record (workers and batches do not matter)."""
    from lsmarm.experiment import closed_loop_trial
    from lsmarm.runner import trial_seed

    r = small_run
    exp = r.experiment
    c = [c for c in r.tests if c.mode == "B" and c.tag("kill") == 60 and c.shape == "line2"][0]
    rec = closed_loop_trial(exp, c, 1, trial_seed(exp.seed_key, c.name, 1, SMALL.seed))
    assert np.array_equal(rec["trace"], r.tests[c][1]["trace"])
    assert not np.array_equal(r.tests[c][0]["trace"], r.tests[c][1]["trace"])


def test_killed_neurons_and_zeroed_weights_change_the_trial(small_run):
    r = small_run
    rate = {k: E.field(r, "rate", mode="B", noise=1.0, kill=k).mean() for k in (0, 60)}
    assert rate[60] < rate[0]  # 60 neurons that never spike
    h0 = E.field(r, "hand", mode="A", rkill=0)
    h60 = E.field(r, "hand", mode="A", rkill=60)
    assert h0.shape == h60.shape and not np.array_equal(h0, h60)


def test_report_rows_have_computed_verdicts(small_run, tmp_path):
    from chapters.ch3 import report

    a = E.analyse(small_run)
    rows = report.rows(small_run, a)
    names = [x.quantity for x in rows]
    assert any("smallest cumulative NCE" in q for q in names) and any("firing rate" in q for q in names)
    assert any("Set B vs Set A" in q for q in names)
    for x in rows:
        assert x.verdict.split(" ")[0] in ("holds", "does", "reproduced", "direction", "not", "n/a"), x.verdict
    best = [x for x in rows if x.quantity.startswith("Group 1: the set")][0]
    means = {s: a["group1"][s]["cells"][(1.0, 0)]["all"].mean() for s in ("A", "B")}
    assert best.ours == min(means, key=means.get) and (best.verdict == "holds") == (best.ours == "B")
    md, js = report.write(small_run, a, tmp_path, rows)
    assert md.exists() and "Chapter 3" in md.read_text()


@pytest.mark.slow
def test_brian2_at_reduced_counts_agrees_statistically(tmp_path):
    """The brian2 preset (sets B and D, 3 training and 4 test trials per line) against the same configuration on
    the native kernel (each backend its own noise): per set, the NCE samples do not differ significantly
    (Mann-Whitney and Welch p >= 0.01) and the mean firing rates agree within 15 %."""
    from chapters.reporting import compare

    cfg = C.BRIAN2.replace(test_trials=10)
    res = {b: E.analyse(E.Ch3Experiment(cfg.replace(backend=b)).run(tmp_path, workers=1, progress=False))
           for b in ("native", "brian2")}
    for s in cfg.sets:
        a, b = (res[k]["group1"][s]["cells"][(1.0, 0)]["all"] for k in ("native", "brian2"))
        c = compare(a, b)
        print(f"Set {s}: native {a.mean():.4f} (n {a.size}), brian2 {b.mean():.4f}: Welch p {c.p_welch:.3g}, "
              f"Mann-Whitney p {c.p_rank:.3g}")
        assert c.p_welch >= 0.01 and c.p_rank >= 0.01
        ra, rb = (np.mean([res[k]["group1"][s]["intact"][n]["rate"].mean() for n in C.LINES]) for k in ("native", "brian2"))
        print(f"Set {s}: rate native {ra:.1f} Hz, brian2 {rb:.1f} Hz")
        assert abs(ra - rb) <= 0.15 * ra


def test_the_clean_readout_has_no_ols_noise():
    """Figures 3.10 / 3.12: Set C's readout also trained without the noise on X and y."""
    from lsmarm.experiment import Condition

    exp = E.Ch3Experiment(C.Ch3Config(sets=("C",), train_trials=1))
    conds = exp.training_conditions()
    clean = Condition("train", mode="C", tags=(("clean", 1),))
    assert conds == [Condition("train", mode="C"), clean]
    for cond, noisy in ((clean, False), (Condition("train", mode="C"), True)):
        tf = exp.training(cond)
        tf.inputs(np.random.default_rng(0))
        X, y = tf.rows(np.zeros((251, 600)))
        tau = exp.teachers[500.0][1].tau
        want = np.vstack([tau[1:], [[0.0, 0.0]], tau[:1]])  # the next step's torque (the author's y[1:] + [0])
        assert (np.abs(X).max() > 0) == noisy and np.array_equal(y, want) != noisy


FIT = C.Ch3Config(sets=("C",), train_trials=2, test_trials=2, noise_levels=(1.0,), kill_levels=(0,), readout_trials=0,
                  generalisation_trials=0, clean_readout=False, fit_trials=3)


def test_figure_3_14_runs_open_loop_trials_of_set_cs_readout(tmp_path):
    """The open-loop conditions (Figure 3.14): fit_trials teacher-forced trials per line of Set C's readout on its
    training inputs, each a pure function of (configuration, seed); the stored output is Set C's readout applied to
    the liquid's filtered states at every step (recomputed here through the library's open-loop trial)."""
    from lsmarm.experiment import OpenLoop, run_open_loop, test_trial
    from lsmarm.runner import trial_seed

    r = E.Ch3Experiment(FIT).run(tmp_path, workers=1, progress=False)
    exp = r.experiment
    opens = [c for c in r.tests if c.tag("open") == "loop"]
    assert sorted(c.name for c in opens) == [f"line{n}-C-open-loop" for n in C.LINES]
    c = [c for c in opens if c.shape == "line2"][0]
    assert sorted(r.tests[c]) == [0, 1, 2] and r.tests[c][0]["output"].shape == (251, 2)
    seed = trial_seed(exp.seed_key, c.name, 1, FIT.seed)
    assert np.array_equal(test_trial(exp, c, 1, seed)["output"], r.tests[c][1]["output"])
    ol = exp.trial(c, 1, seed)
    assert isinstance(ol, OpenLoop)
    coef, icpt = r.readout(mode="C").pair()
    res = run_open_loop(ol, seed)
    np.testing.assert_allclose(res.output, res.filtered[0] @ coef.T + icpt, rtol=0, atol=1e-12)
    # its inputs are line 2's training inputs with Set C's index noise on the torques only (Table 3.1)
    clean = exp.reach_training("C").clean[2]
    active = ol.inputs(np.random.default_rng(3))
    assert np.array_equal(active[:, :4], clean[:, :4]) and not np.array_equal(active[:, 4:], clean[:, 4:])
    assert not np.array_equal(r.tests[c][0]["output"], r.tests[c][1]["output"])
    a = E.analyse(r)
    assert set(a["fit"]) == set(C.LINES) and a["fit"][2].shape == (3, 251, 2)
    assert E.field(r, "nce", mode="C", noise=1.0, kill=0).shape == (4 * FIT.test_trials,)  # closed loops unchanged
    from chapters.ch3 import figures, report

    assert "open-loop trials on the training inputs" in report.fit_table(r, a)
    paths = figures.fig_training_fit(exp, a, tmp_path / "fig")
    assert [p.name for p in paths] == ["fig3_14_training_fit.png", "fig3_14_training_fit.pdf"]


def test_fit_scores_by_hand():
    out = np.array([[[1.0, 0.0], [3.0, 2.0]], [[1.0, 2.0], [3.0, 0.0]]])  # 2 trials, 2 steps, 2 outputs
    target = np.array([[1.0, 1.0], [3.0, 1.0]])
    sc = E.fit_scores(out, target)
    assert np.allclose(sc["rmse"], [0.0, 1.0])
    assert np.isclose(sc["r2"][0], 1.0) and sc["r2"][1] == -np.inf  # a constant target: SS_tot 0


def test_rate_dips_by_hand():
    r = np.full(40, 200.0)
    r[[10, 17, 30]] = [5.0, 99.0, 101.0]
    assert E.rate_dips(r, 0.5, 4).tolist() == [10, 17]  # 101 is not below half of 200
    r[2] = 0.0
    assert E.rate_dips(r, 0.5, 4).tolist() == [10, 17]  # closer than 4 steps to the start: not judged


def test_the_dips_are_brian_14s_suppressed_steps(small_run):
    """Figure 3.20's vertical white lines: under the brian1.4 rule the population rate of Set B dips exactly at the
    steps after those where Brian 1.4's float test k dt + gap <= (k + 1) dt fails (every neuron that spiked on the
    step before is suppressed); the dip row's frequency is 1 / the last interval."""
    from chapters.ch3 import report
    from lsmarm.params import BRIAN_ERA_PARAMS, brian14_times

    a = E.analyse(small_run)
    d = a["group1"]["B"]
    dt_s, gap = brian14_times(BRIAN_ERA_PARAMS)
    h = C.BOUNDS["dip_half_window"]
    want = [k + 1 for k in range(250) if not (k * dt_s + gap <= (k + 1) * dt_s) and h <= k + 1 < 250 - h]
    assert d["dips"].tolist() == want
    row = report.dip_row(d)
    assert np.isclose(row.ours, 1000.0 / (E.DT_MS * (want[-1] - want[-2])))
    assert row.verdict == ("holds" if 12.0 <= row.ours <= 20.0 else "does not hold")
