"""Chapter 6: configuration, command line, the claims' tests, a tiny end-to-end run, and the author's
readouts on our liquids at a reduced count."""

import json

import numpy as np
import pytest

from chapters.ch6 import CHAPTER, experiment, outputs, report
from chapters.ch6.config import (DEMO, THESIS, THESIS_LEVELS, THESIS_RESULTS, Ch6Config)
from lsmarm.experiment import Condition
from lsmarm.metrics import dtw
from lsmarm.tasks import shape_path

main = CHAPTER.main
SIDE = float(np.ptp(shape_path("square")[:, 0]))


def test_thesis_config_is_the_thesis():
    assert (THESIS.train_trials, THESIS.test_trials, THESIS.steps, THESIS.noise_sigma, THESIS.alpha) == \
        (100, 100, 2000, 1.0, 1.0)
    assert THESIS.large_trials == 0  # the thesis's 100 per level are the sample; the verdicts bootstrap them
    assert THESIS.levels == THESIS_LEVELS == (1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0)
    assert THESIS.systems == ("modular", "monolithic")
    assert 2 * len(THESIS.levels) * THESIS.test_trials == THESIS_RESULTS["runs"]
    assert Ch6Config(level_step=0.5).levels == (1.0, 1.5, 2.0)
    assert Ch6Config(level_max=1.0).levels == (1.0,)
    assert DEMO.levels == (1.0, 1.5, 2.0)


@pytest.mark.parametrize("kw, msg", [
    ({"systems": ("maass",)}, "unknown systems"),
    ({"level_min": 2.0, "level_max": 1.0}, "level_max=1 must be at least level_min=2"),
    ({"level_step": 0.0}, "level_step=0.0 is out of range"),
    ({"level_step": 0.001}, "allowed at most 201"),
    ({"large_trials": 150}, "large_trials=150 must be 0 or at least twice"),
    ({"large_trials": -1}, "large_trials=-1 is out of range"),
    ({"test_trials": 1}, "test_trials=1"),
    ({"backend": "nest"}, "backend='nest'"),
    ({"readouts": "theirs"}, "readouts='theirs'"),
])
def test_bad_config_is_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Ch6Config(**kw)


def test_cli_refuses_bad_values_and_help_is_generated(capsys, tmp_path):
    out = tmp_path / "r"
    assert main(["--trials", "0", "--quiet", "--out", str(out)]) == 2
    assert "test_trials=0 is out of range; allowed integers in [2, 10000]" in capsys.readouterr().err
    assert main(["--level-max", "0.5", "--out", str(out)]) == 2
    assert "level_max=0.5 must be at least level_min=1" in capsys.readouterr().err
    assert main(["--systems", "modular", "maass", "--out", str(out)]) == 2
    assert "unknown systems ['maass']" in capsys.readouterr().err
    assert not out.exists()  # nothing was started
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name, default, p in Ch6Config.params():
        assert (p.flag or "--" + name.replace("_", "-")) in text
        assert p.help in text
    assert "(default 1.0 nA; allowed [0, 100] nA)" in text
    assert "--demo" in text and "--seeds" in text


def test_claim_tests_hold_on_the_thesis_readings_and_can_fail():
    """The tests behind the claim rows, applied to Figure 6.8's readings, say what the thesis says; each
    fails on a curve that contradicts it."""
    mod = report._thesis_means("modular")
    mono = report._thesis_means("monolithic")
    assert report.flat_test(mod)[1] and not report.flat_test(mono)[1]
    assert report.line_test(mod)[1] and not report.line_test(mono)[1]
    assert report.rising_test(mono)[1] and not report.rising_test(mod)[1]  # Modular dips at 1.1
    assert report.graceful_test(mod)[1] and report.graceful_test(mono)[1]
    value, holds = report.slope_test(mod, mono)
    assert holds and value["ratio"] == pytest.approx(1.07, abs=0.01) and value["Modular R^2"] > 0.97
    step = {a: (30.0 if a < 1.5 else 100.0) for a in mod}  # a catastrophic failure at 1.5
    assert report.graceful_test(step)[1] is False
    assert report.slope_test(mono, {a: 20.0 + a for a in mono})[1] is False  # a near-flat Monolithic
    assert report.flat_test({1.0: 1.0})[0] is None  # no level to judge: n/a, never a verdict


def test_rectangle_detector():
    ref = shape_path("square")
    assert experiment.draws_rectangle(ref, SIDE)
    assert experiment.draws_rectangle(0.5 * ref + 0.01, SIDE)  # a smaller rectangle elsewhere
    assert not experiment.draws_rectangle(0.2 * ref, SIDE)  # too small
    assert not experiment.draws_rectangle(ref[:600], SIDE)  # 2.4 sides: turns 230 degrees
    th = np.linspace(0.0, 2 * np.pi, 1000)
    assert not experiment.draws_rectangle(0.08 * np.c_[np.cos(th), np.sin(th)], SIDE)  # a circle
    assert not experiment.draws_rectangle(np.c_[np.linspace(0, 0.1, 50), np.zeros(50)], SIDE)  # a line


def test_rectangle_detector_on_the_authors_squares(author_data):
    """The author's chapter-5 V-REP squares: every complete parallel square is a rectangle (the one whose
    pen stops a side short is not), none of his serial ones is."""
    from lsmarm.thesis_data import load_pickle

    d = author_data / "IJCNN2016" / "square" / "tests"
    par_tips, par_cost = load_pickle(d / "baxter_xyz_dtw_parallel.pickle")
    ser_tips, _ = load_pickle(d / "baxter_xyz_dtw_true_serial.pickle")
    par = [experiment.draws_rectangle(np.asarray(t)[:, :2], SIDE) for t in par_tips]
    assert par == [c < 50.0 for c in par_cost]  # 9 of 10 (trial 1 costs 50.8 m and turns 219 degrees)
    assert not any(experiment.draws_rectangle(np.asarray(t)[:, :2], SIDE) for t in ser_tips)


def test_figure_trials_follow_the_authors_rule():
    class L:
        def __init__(self, x):
            self.sample, self.n = np.asarray(x, dtype=float), len(x)

    a = L([5, 1, 9, 3])
    b = L([2, 8, 4, 7])
    # sorted together: 1(a1) 2(b0) 3(a3) 4(b2) 5(a0) 7(b3) 8(b1) 9(a2); every 2nd: a1, a3, a0, b1
    assert experiment.figure_trials(a, b, k=4) == [0, 1, 3]


def test_tiny_run_end_to_end(tmp_path):
    cfg = Ch6Config(train_trials=2, test_trials=2, large_trials=4, steps=60, level_step=0.5, train_steps=200)
    res = experiment.run(cfg, out=tmp_path / "r", workers=1, progress=False)
    assert [c.name for c in res.readouts] == [f"train-square-modular-L{k}" for k in range(5)] + \
        ["train-square-monolithic"]
    assert res.readout(mode="modular", liquid=3).coef.shape == (4, 600)
    mono = res.readout(mode="monolithic")
    assert mono.coef.shape == (4, 3000) and mono.fit["n_rows"] == 2 * 199
    assert [c.name for c in res.tests] == ["square-modular-1", "square-modular-1.5", "square-modular-2",
                                           "square-monolithic-1", "square-monolithic-1.5", "square-monolithic-2"]
    # noise: the training sigma is noise_sigma, a test's is A_noise x noise_sigma
    exp = res.experiment
    assert exp.training(Condition("train", shape="square", mode="monolithic")).noise_sigma == 1.0
    ens = exp.ensemble(Condition(shape="square", mode="monolithic", level=1.5), 0, 1)
    assert ens.noise_sigma == 1.5 and ens.task.mode == "monolithic" and len(ens.task.readouts) == 1
    a = experiment.analyse(res)
    lv = a["by"][("modular", 1.0)]
    assert lv.N == 4 and lv.n == 2 and lv.tips.shape == (4, 61, 3)
    assert a["by"][("monolithic", 2.0)].N == 2
    # the stored cost is the DTW of the translated tip: trial 0 starts at the square's first point
    ref = shape_path("square")
    assert np.allclose(lv.tips[:, 0, :2], ref[0]) and np.all(lv.tips[:, 0, 2] == 0)
    assert lv.dtw[1] == dtw(ref, lv.tips[1, :, :2])
    assert sorted(lv.commands) == [0, 1, 2, 3] and lv.commands[0].shape == (61, 4)
    out = outputs.outputs(res, tmp_path / "fig", figures=True)
    names = {p.name for p in out.files}
    for stem in ("fig6_3_snr", "fig6_4_square_joints", "fig6_5a_dtw_1", "fig6_5b_dtw_1_5", "fig6_5c_dtw_2",
                 "fig6_6_modular_3d_2", "fig6_7_monolithic_3d_2", "fig6_8_dtw_against_noise"):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names
    rows = json.loads((tmp_path / "fig" / "report.json").read_text())["rows"]
    assert {"quantity", "thesis", "ours", "median", "interval", "percentile", "verdict"} <= set(rows[0])
    q = {r["quantity"]: r for r in rows}
    assert q["Modular: raw DTW mean at A_noise 1"]["thesis"] == 30.93
    assert q["Modular: raw DTW mean at A_noise 1"]["N"] == 4
    assert q["Monolithic: raw DTW mean at A_noise 1.5"]["thesis"] == 59.0
    assert q["A_noise 2: Monolithic against Modular (raw DTW, 2 trials each)"]["kind"] == "comparison"
    assert all(r["verdict"] for r in rows)
    # resuming the same configuration runs nothing new and gives the same numbers
    res2 = experiment.run(cfg, out=tmp_path / "r", workers=1, progress=False)
    assert np.array_equal(experiment.analyse(res2)["by"][("modular", 1.0)].dtw, lv.dtw)


def test_author_readouts_on_our_liquids(tmp_path, author_data):
    """The author's ICONIP2016 Modular and Monolithic readouts, run on our re-created liquids with our
    kernel at A_noise 1.0, draw the square (an independent re-run of them measured Modular 28.9 m and
    Monolithic 28.6 m, median 13.8 m, over 100 trials)."""
    cfg = Ch6Config(readouts="author", test_trials=8, level_max=1.0)
    res = experiment.run(cfg, out=tmp_path, workers=1, progress=False, author_data=author_data)
    assert res.readout(mode="monolithic").coef.shape == (4, 3000) and not res.readout(mode="monolithic").fit
    a = experiment.analyse(res)
    mod, mono = a["by"][("modular", 1.0)].dtw, a["by"][("monolithic", 1.0)].dtw
    # measured with this code (8 trials each): Modular mean 32.95 m, Monolithic 29.15 m, each with one stuck trial
    # (119.5 and 140.7 m) and seven that draw the square (Modular 6.6-25.5 m, Monolithic 5.3-15.7 m); no BLAS runs
    # in the loop and the kernel gives the same bits on every instruction set, so the +-0.5 m margin only
    # absorbs libm's exp
    assert 32.45 < mod.mean() < 33.45
    assert 28.65 < mono.mean() < 29.65
    assert (mod < 30.0).sum() == 7 and (mono < 20.0).sum() == 7


def test_folders_and_result_names():
    assert str(outputs.folder(THESIS, "thesis")) == "figures/ch6"
    assert str(outputs.folder(DEMO, "demo")) == "figures/ch6/demo"
    assert str(outputs.folder(THESIS.replace(readouts="author", level_max=1.0), "thesis")) == \
        "figures/ch6/author-readouts"
    assert str(outputs.folder(THESIS.replace(seed=3), "thesis")) == "figures/ch6/seed-3"
    a = experiment.experiment_name(Ch6Config(test_trials=10))
    assert a == experiment.experiment_name(Ch6Config(test_trials=10))
    assert a != experiment.experiment_name(Ch6Config(test_trials=11))


def test_chapter_composes_the_library():
    """The layering contract's chapter rule (tests/test_layering.py) for this package too."""
    from tests.test_layering import test_chapters_have_no_argument_parsing_or_training_loop

    test_chapters_have_no_argument_parsing_or_training_loop("chapters.ch6")
