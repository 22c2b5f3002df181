"""Chapter 5: configuration, command line, a tiny end-to-end run, and (slow) the reduced chapter."""

import json

import numpy as np
import pytest

from chapters.ch5 import CHAPTER, experiment, report
from chapters.ch5.config import THESIS, Ch5Config

main = CHAPTER.main


def test_thesis_config_is_the_thesis():
    assert (THESIS.train_trials, THESIS.test_trials, THESIS.steps, THESIS.noise_sigma) == (100, 10, 2000, 1.0)
    assert THESIS.shapes == ("square", "triangle", "circle")


@pytest.mark.parametrize("kw, msg", [
    ({"shapes": ("hexagon",)}, "unknown shapes"),
    ({"train_trials": 0}, "train_trials=0 is out of range"),
    ({"test_trials": 1}, "test_trials=1"),
    ({"noise_sigma": -1.0}, "noise_sigma=-1.0"),
    ({"backend": "nest"}, "backend='nest'"),
    ({"readouts": "author", "liquids": "random"}, "needs liquids='thesis'"),
])
def test_bad_config_is_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Ch5Config(**kw)


def test_cli_refuses_bad_values(capsys, tmp_path):
    out = tmp_path / "r"
    assert main(["--trials", "0", "--quiet", "--out", str(out)]) == 2
    assert "test_trials=0 is out of range; allowed integers in [2, 10000]" in capsys.readouterr().err
    assert main(["--backend", "nest", "--out", str(out)]) == 2
    assert "backend='nest' is not allowed; choose one of ('native', 'brian2', 'spinnaker')" in capsys.readouterr().err
    assert main(["--seed", "-1", "--out", str(out)]) == 2
    assert "seed=-1 is out of range" in capsys.readouterr().err
    assert main(["--workers", "0", "--out", str(out)]) == 2
    assert "workers=0 is out of range" in capsys.readouterr().err
    assert not out.exists()  # nothing was started
    (tmp_path / "file").write_text("x")
    assert main(["--out", str(tmp_path / "file")]) == 2
    assert "is a file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--trials", "ten"])  # not a number: argparse's own message


def test_help_is_generated_from_the_config(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name, default, p in Ch5Config.params():
        flag = p.flag or "--" + name.replace("_", "-")
        assert flag in text
        assert p.help in text
    assert "(default 1.0 nA; allowed [0, 100] nA)" in text
    assert "--demo" in text and "train_trials=20" in text


def test_tiny_run_end_to_end(tmp_path):
    cfg = Ch5Config(shapes=("square",), train_trials=2, test_trials=2, large_trials=4, steps=60, n_liquids=2)
    res = experiment.run(cfg, out=tmp_path / "r", workers=1, progress=False)
    a = experiment.analyse(res)["square"]
    for m in ("parallel", "serial"):
        assert a["raw"][m].shape == (2,) and np.all(a["raw"][m] > 0)
        assert a["tips"][m].shape == (2, 61, 3)
    assert [c.name for c in res.readouts] == ["train-square-L0", "train-square-L1"]
    assert [c.name for c in res.tests] == ["square-parallel", "square-serial"]
    assert res.readout(liquid=1).coef.shape == (4, 600)
    md, js = report.write(res, experiment.analyse(res), tmp_path / "fig")
    rows = json.loads(js.read_text())["rows"]
    assert {"quantity", "thesis", "ours", "median", "interval", "percentile", "verdict"} <= set(rows[0])
    assert "square parallel: normalised DTW mean" in md.read_text()
    assert a["n"] == 2 and a["N"] == 4 and a["raw_all"]["parallel"].shape == (4,)
    assert np.array_equal(a["raw"]["parallel"], a["raw_all"]["parallel"][:2])
    # resuming the same configuration runs nothing new and gives the same numbers
    res2 = experiment.run(cfg, out=tmp_path / "r", workers=1, progress=False)
    b = experiment.analyse(res2)["square"]
    assert np.array_equal(a["raw"]["parallel"], b["raw"]["parallel"])


def test_reduced_chapter_parallel_beats_serial_on_the_square(tmp_path):
    cfg = Ch5Config(shapes=("square",), train_trials=20, test_trials=6, large_trials=0)
    res = experiment.run(cfg, out=tmp_path, workers=2, progress=False)
    a = experiment.analyse(res)["square"]
    assert a["raw"]["parallel"].mean() < a["raw"]["serial"].mean()


def test_author_readouts_on_our_liquids_reproduce_the_pipeline(tmp_path, author_data):
    """The author's trained readouts, run on our re-created liquids with our kernel, draw the square:
    the most direct check that liquid, encoding, filter and readout application are the thesis's.
    (Random readouts never get below ~100 m; the independent re-implementation measured 21.6 / 67.2.)"""
    cfg = Ch5Config(shapes=("square",), readouts="author", test_trials=6, large_trials=0)
    res = experiment.run(cfg, out=tmp_path, workers=1, progress=False, author_data=author_data)
    a = experiment.analyse(res)["square"]
    # measured 25.52 m (trials 17.2-29.1 m) and serial 93.05 m with this code; no BLAS runs here and the
    # kernel gives the same bits on every instruction set, so the +-0.5 m margin only absorbs libm's exp
    assert 25.02 < a["raw"]["parallel"].mean() < 26.02
    assert a["raw"]["parallel"].max() < 30.0
    assert 92.5 < a["raw"]["serial"].mean() < 93.6


def test_changed_parameters_get_their_own_result_folder():
    a = experiment.experiment_name(Ch5Config(test_trials=10))
    assert a == experiment.experiment_name(Ch5Config(test_trials=10))
    assert a != experiment.experiment_name(Ch5Config(test_trials=11))


def test_outputs_run_the_replay_beside_the_figures_and_report_the_same(tmp_path):
    from chapters.ch5 import outputs

    cfg = Ch5Config(shapes=("square",), train_trials=2, test_trials=2, large_trials=4, steps=60, n_liquids=2)
    res = experiment.run(cfg, out=tmp_path / "r", workers=1, progress=False)
    with_figs = outputs.outputs(res, tmp_path / "a", figures=True)
    without = outputs.outputs(res, tmp_path / "b", figures=False)
    pngs = {p.name for p in with_figs.files if p.suffix == ".png"}
    assert {"fig5_4_shapes.png", "fig5_19_square_dtw.png", "fig5_7_square_parallel_overlay.png"} <= pngs
    assert (tmp_path / "a" / "baxter_square_parallel_playback.csv").exists()  # written by the replay job in the pool
    text = {k: (tmp_path / k / "report.md").read_text() for k in ("a", "b")}
    replay = [t[t.index("MuJoCo replay"):].split("\n## ")[0].replace(str(tmp_path / k), "") for k, t in text.items()]
    assert "| square | parallel |" in replay[0] and replay[0] == replay[1]
    rendered = "baxter_square_parallel.png" in pngs
    assert rendered != ("Baxter rendering skipped" in text["a"])  # the picture, or the warning saying why not
