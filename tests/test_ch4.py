"""Chapter 4: the liquid, the lines' placement and reachability, the raw-joint input grid, the per-line
de-normalisation, the closed loop (kernel and host paths), a tiny end-to-end run, and Brian2 at a tiny count."""

import json
from pathlib import Path

import numpy as np
import pytest

from chapters.ch4 import CHAPTER, experiment as E, report
from chapters.ch4.config import BOUNDS, THESIS, THESIS_LINES, Ch4Config

main = CHAPTER.main
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def lines():
    return E.place_lines(THESIS)


def tiny(**kw) -> Ch4Config:
    base = dict(train_trials=4, test_trials=2, large_trials=4, movement_ms=100.0)
    base.update(kw)
    return Ch4Config(**base)


# --------------------------------------------------------------------------------------------------
# configuration and command line


def test_thesis_config_is_the_thesis():
    c = THESIS
    assert (c.train_trials, c.test_trials, c.per_joint, c.amplitude, c.current_scale) == (200, 10, 75, 105.0, 0.1)
    assert c.lines == (1, 2, 3, 4) and c.movement_ms == 500.0 and (c.x_noise, c.y_noise) == (0.1, 0.01)
    assert c.liquid_seed == 93200 and c.input_noise and c.backend == "native"


@pytest.mark.parametrize("kw, msg", [
    ({"lines": (5,)}, "unknown lines"),
    ({"test_trials": 10, "large_trials": 15}, "large_trials=15 must be 0 or at least twice"),
    ({"loop": "gpu"}, "loop='gpu' is not allowed"),
    ({"backend": "nest"}, "backend='nest' is not allowed"),
    ({"per_joint": 151}, "per_joint=151 is out of range"),
    ({"train_trials": 1, "lines": (1,), "movement_ms": 100.0}, "49 training rows"),
])
def test_bad_config_is_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Ch4Config(**kw)


def test_cli_refuses_bad_values_and_help_lists_every_field(capsys, tmp_path):
    assert main(["--trials", "1", "--quiet", "--out", str(tmp_path / "r")]) == 2
    assert "test_trials=1 is out of range" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name, _, p in Ch4Config.params():
        assert (p.flag or "--" + name.replace("_", "-")) in text
    assert "--brian2" in text and "--demo" in text


def test_chapter_package_composes_the_library():
    """As tests/test_layering.py asks of every chapter: no argument parsing, seed derivation or training loop."""
    for path in (ROOT / "chapters" / "ch4").rglob("*.py"):
        text = path.read_text()
        for banned in ("argparse", "SeedSequence(seed", "spawn(", "partial_fit(", "run_trials("):
            assert banned not in text, f"{path.relative_to(ROOT)} contains {banned!r}"


# --------------------------------------------------------------------------------------------------
# the liquid


def test_chapter3_liquid_is_the_librarys_bit_for_bit(brian_era_spec):
    fast = E.chapter3_liquid(93200)
    for name in ("positions", "inhibitory", "pre", "post", "weight", "delay", "U", "D", "F"):
        assert np.array_equal(getattr(fast, name), getattr(brian_era_spec, name)), name
    assert fast.checksum() == brian_era_spec.checksum() and fast.meta == brian_era_spec.meta
    assert (fast.semantics, fast.stp, fast.v_reset_per_spike) == ("exact", True, True)


def test_chapter4_liquid_has_no_stp_and_a_tenth_of_the_noise():
    spec = E.chapter4_liquid(THESIS)
    assert spec.stp is False and spec.semantics == "exact"
    assert spec.params.i_noise == pytest.approx(0.1) and spec.params.i_offset == pytest.approx((1.35, 1.45))


# --------------------------------------------------------------------------------------------------
# the lines on the table


def test_lines_are_chapter3s_divided_by_3_at_the_origin(lines):
    from lsmarm.tasks import arm_line

    origin = np.array([THESIS.origin_x, THESIS.origin_y])
    for n, s in lines.items():
        assert np.allclose(s.xy, origin + arm_line(n, 500.0) / 3.0, atol=0, rtol=0)
        start, end = np.round(s.xy[0] - origin, 2), np.round(s.xy[-1] - origin, 2)
        assert np.allclose([start, end], THESIS_LINES[n], atol=1e-12)
    assert len(lines[1].xy) == 250


def test_every_line_is_reachable_with_the_pen_vertical(lines):
    from lsmarm.robots import baxter

    lo, hi = baxter.LOWER[list(baxter.ACTIVE)], baxter.UPPER[list(baxter.ACTIVE)]
    for n, s in lines.items():
        tip, z = baxter.pen_pose(s.teacher)
        assert np.abs(tip[:, :2] - s.xy).max() < 1e-7
        assert np.abs(tip[:, 2] - baxter.TABLE_Z).max() < 1e-7
        assert baxter.pen_tilt_deg(s.teacher).max() < 1e-4
        assert np.all(s.teacher > lo) and np.all(s.teacher < hi)
        assert np.abs(np.diff(s.teacher, axis=0)).max() < 0.01  # continuous: no IK branch jump
    starts = np.array([s.teacher[0] for s in lines.values()])
    gaps = np.linalg.norm(starts[:, None] - starts[None], axis=2)
    assert gaps[~np.eye(4, dtype=bool)].min() > 0.1  # four different start poses


def test_an_unreachable_origin_is_refused():
    with pytest.raises(ValueError, match="unreachable|did not converge|outside the joint limits"):
        E.place_lines(Ch4Config(origin_x=0.9, origin_y=0.9, lines=(1,), movement_ms=20.0, train_trials=100))


# --------------------------------------------------------------------------------------------------
# the input code and the de-normalisation


def test_raw_joint_grid_gives_every_line_its_own_start_pattern(lines):
    from lsmarm.encoding import PopulationCode

    code = E.joint_code(lines, 75, 105.0)
    assert code.n_inputs == 300 and code.group_size == 75 and code.slice_size == 150 and code.excitatory_only
    allj = np.concatenate([s.teacher for s in lines.values()])
    for j, g in enumerate(code.grids):
        assert g[0] == allj[:, j].min() and g[-1] == allj[:, j].max()
    starts = {n: tuple(code.indices(s.teacher[0])[0]) for n, s in lines.items()}
    assert len(set(starts.values())) == 4
    # a grid of per-line normalised joints (chapter 5's kind) would give every line the same start pattern
    same = PopulationCode(grids=tuple(np.linspace(-1, 1, 75) for _ in range(4)), slice_size=150, amplitude=105.0)
    assert len({tuple(same.indices((s.teacher[0] - s.bias) / s.gain)[0]) for s in lines.values()}) == 1
    proj = code.projection(E.chapter4_liquid(THESIS).inhibitory)
    assert proj.post.max() < 600


def test_each_normalised_joint_curve_goes_from_0_to_1(lines):
    for s in lines.values():
        y = (s.teacher - s.bias) / s.gain
        assert np.allclose(y[0], 0.0, atol=0) and np.allclose(y.max(axis=0), 1.0, rtol=0, atol=1e-15)
    t = np.array([[0.0, 1.0], [-0.5, 2.0], [-0.2, 3.0]])
    bias, gain = E.line_normalisation(t)
    assert np.array_equal(bias, [0.0, 1.0]) and np.array_equal(gain, [-0.5, 2.0])  # signed: a falling joint too
    with pytest.raises(ValueError, match="does not move"):
        E.line_normalisation(np.ones((5, 4)))


def test_the_closed_loop_denormalises_by_the_lines_bias_and_gain(lines):
    """Command k + 1 = bias + (filtered state after step k . coef + intercept) * gain on the host path; the
    kernel path (bias and gain folded into the readout) gives the same commands."""
    from lsmarm import backends
    from lsmarm.backends import TrialSetup
    from lsmarm.readout import filter_states

    code = E.joint_code(lines, 75, 105.0)
    spec = E.chapter4_liquid(THESIS)
    rng = np.random.default_rng(4)
    coef, icpt = rng.normal(0.0, 0.002, (4, 600)), rng.normal(0.0, 0.01, 4)
    s = lines[3]
    native = backends.get("native")
    host = native.closed_loop([spec], E.line_task(code, coef, icpt, s, "host"), [TrialSetup(seed=8)],
                              record_spikes=True)
    kernel = native.closed_loop([spec], E.line_task(code, coef, icpt, s, "kernel"), [TrialSetup(seed=8)])
    x = filter_states(host.spikes[0], dt=2.0)
    want = s.bias + (x @ coef.T + icpt) * s.gain
    assert host.command.shape == (250, 4) and np.array_equal(host.command[0], s.teacher[0])
    np.testing.assert_allclose(host.command[1:], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kernel.command, host.command, rtol=0, atol=1e-12)
    # the input at step k is the fed-back command itself on the raw grid
    assert np.array_equal(E.RawJoints().values(3, None, host.command[3]), host.command[3])


def test_line_cycle_interleaves_the_lines_and_draws_its_noise_from_the_trial(lines):
    code = E.joint_code(lines, 75, 105.0)
    cyc = E.LineCycle(lines, code, True, 0.1, 0.01)
    seen = []
    for k in range(8):
        act = cyc.inputs(np.random.default_rng(k))
        seen.append(cyc.pending[0])
        assert act.shape == (250, 4) and np.all(np.abs(act - code.indices(lines[seen[-1]].teacher)) <= 1)
        X, y = cyc.rows(np.zeros((250, 600)))
        assert X.shape == (249, 600) and y.shape == (249, 4)
        assert 0.09 < X.std() < 0.11
    assert seen == [1, 2, 3, 4, 1, 2, 3, 4]
    a, b = E.LineCycle(lines, code, True, 0.1, 0.01), E.LineCycle(lines, code, True, 0.1, 0.01)
    ra, rb = (c.inputs(np.random.default_rng(5)) for c in (a, b))
    assert np.array_equal(ra, rb) and np.array_equal(a.rows(np.ones((250, 600)))[0], b.rows(np.ones((250, 600)))[0])
    with pytest.raises(RuntimeError, match="before inputs"):
        a.rows(np.zeros((250, 600)))
    a.inputs(np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="twice"):
        a.inputs(np.random.default_rng(0))


# --------------------------------------------------------------------------------------------------
# analysis helpers


def test_lag_and_slope_measures():
    from lsmarm.tasks import minimum_jerk

    teacher = minimum_jerk([0.0, 0.0], [1.0, 2.0], 500.0)
    late = np.vstack([np.repeat(teacher[:1], 12, axis=0), teacher[:-12]])  # 24 ms late
    assert np.array_equal(E.joint_lags(late, teacher, np.array([1.0, 2.0]), 50), [12, 12])
    assert np.array_equal(E.joint_lags(teacher, teacher, np.array([1.0, 2.0]), 50), [0, 0])
    grow = np.tile(np.linspace(0, 0.02, 250), (3, 1))
    assert np.all(E.second_half_slope(grow, 0.2) > 0) and np.all(E.second_half_slope(grow[:, ::-1], 0.2) < 0)
    assert E.segment_distance(np.array([[0.5, 0.3], [2.0, 0.0]]), np.zeros(2), np.array([1.0, 0.0])) == \
        pytest.approx([0.3, 1.0])


# --------------------------------------------------------------------------------------------------
# runs


def test_tiny_run_end_to_end(tmp_path):
    from chapters.ch4 import outputs
    from lsmarm.robots.baxter import read_playback_csv

    cfg = tiny()
    res = E.run(cfg, out=tmp_path / "r", workers=1, progress=False)
    assert [c.name for c in res.readouts] == ["train-cpg", "train-ch3"]
    assert [c.name for c in res.tests] == [f"line{n}-cpg" for n in (1, 2, 3, 4)] + \
        [f"line{n}-ch3" for n in (1, 2, 3, 4)]
    assert res.readout(mode="cpg").coef.shape == (4, 600) and res.readout(mode="ch3").coef.shape == (2, 600)
    assert res.readout(mode="cpg").fit["n_rows"] == 4 * 4 * 49
    a = E.analyse(res)
    T = 50
    for n, d in a["lines"].items():
        assert d["command"].shape == (4, T, 4) and d["tip"].shape == (4, T, 3) and d["N"] == 4
        assert np.array_equal(d["command"][:, 0], np.tile(res.experiment.lines[n].teacher[0], (4, 1)))
        assert np.all(np.isfinite(d["tip_err"])) and d["lags"].shape == (4, 4)
    assert set(a["ch3"]) == {1, 2, 3, 4} and a["ch3"][1]["err"].shape == (2, T)
    out = outputs.outputs(res, tmp_path / "fig", figures=True)
    md = (tmp_path / "fig" / "report.md").read_text()
    js = json.loads((tmp_path / "fig" / "report.json").read_text())
    for q in ("line 2 lags by a constant delay", "the error does not accumulate", "repeatability",
              "chapter 3 Set B (ours): the error accumulates", "the lines start from different input patterns"):
        assert q in md
    claims = [r for r in js["rows"] if r["kind"] == "claim"]
    assert claims and all(r["verdict"] in ("holds", "does not hold", "n/a (undefined)") for r in claims)
    assert "origin" in js["header"]["choice: lines' placement"]
    pngs = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert pngs == sorted(f"{f}.png" for f in ("fig4_2_lines", "fig4_4_joint_curves", "fig4_5_drawn_lines",
                                               "fig4_5b_deviation", "fig4_6_error", "fig4_ch3_comparison",
                                               "fig4_input_patterns"))
    assert all((tmp_path / "fig" / p.replace(".png", ".pdf")).exists() for p in pngs)
    files = sorted((tmp_path / "fig").glob("baxter_line*_playback.csv"))
    assert files and "## Real robot" in md
    for f in files:
        t, cols = read_playback_csv(f)
        assert len(t) == T and "left_s0" in cols
    assert any("line 1:" in line for line in out.lines)
    # resuming runs nothing new and gives the same trials
    res2 = E.run(cfg, out=tmp_path / "r", workers=1, progress=False)
    assert np.array_equal(res2.stack("command", shape="line2", mode="cpg"), a["lines"][2]["command"])


def test_claims_are_computed_from_the_trials():
    """Each claim's verdict follows its test on hand-made trials (a lagging line 2, one that does not)."""
    T, N = 100, 4

    def line(lag_steps, slope=0.0):
        lags = np.full((N, 4), lag_steps)
        err = np.tile(0.001 + slope * np.arange(T) / T, (N, 1))
        return {"N": N, "T": T, "length": 0.2, "nrmse": np.full((N, 4), 0.02 if lag_steps < 5 else 0.2),
                "lags": lags, "slope": E.second_half_slope(err, 0.2), "start_err": err[:, 1:11].mean(1),
                "end_err": err[:, -10:].mean(1), "jerks": np.ones(N, int), "recovered": np.ones(N, int),
                "fk_slope": E.second_half_slope(err, 0.2), "fk_start_err": err[:, 1:11].mean(1),
                "fk_end_err": err[:, -10:].mean(1),
                "drawn_jerks": np.zeros(N, int), "drawn_recovered": np.zeros(N, int),
                "fk_path_dist": np.zeros((N, T)), "tip": np.zeros((N, T, 3)), "tip_err": err}
    an = {"n": 2, "lines": {1: line(0), 2: line(40), 3: line(1), 4: line(0)}, "ch3": {}}
    verdicts = {q: t(np.arange(2))[1] for q, _, _, t in report.claim_tests(an)}
    assert all(verdicts.values()), verdicts
    an["lines"][3] = line(0, slope=0.01)  # an error that grows over the second half
    an["lines"][2] = line(2)              # line 2 without its lag
    verdicts = {q.split(" (")[0]: t(np.arange(2))[1] for q, _, _, t in report.claim_tests(an)}
    assert verdicts["the error does not accumulate"] is False
    assert verdicts["line 2 lags by a constant delay on all joints"] is False
    assert BOUNDS["accumulate_slope"] == 0.0


def test_brian2_runs_the_training_trial_and_the_closed_loop():
    """Brian2 at a tiny count: a teacher-forced trial of the line's raw-joint input and the closed loop on
    both paths (the kernel-folded task and the host path's input map), from the line's start."""
    pytest.importorskip("brian2")
    from lsmarm import backends
    from lsmarm.backends import TrialSetup
    from lsmarm.experiment import Ensemble, run_ensemble

    cfg = Ch4Config(lines=(1, 3), movement_ms=40.0, train_trials=20, chapter3=False)
    ex = E.Ch4Experiment(cfg)
    brian = backends.get("brian2")(ex.spec, ex.code)
    brian.reset(TrialSetup(seed=1))
    r = brian.run(ex.code.indices(ex.lines[1].teacher), filtered=True)
    assert r.filtered.shape == (20, 600) and r.spikes.any()
    rng = np.random.default_rng(2)
    coef, icpt = rng.normal(0.0, 0.002, (4, 600)), np.zeros(4)
    s = ex.lines[3]
    cmds = [run_ensemble(Ensemble([ex.spec], E.line_task(ex.code, coef, icpt, s, loop), backend="brian2"), 5).command
            for loop in ("kernel", "host")]
    for c in cmds:
        assert c.shape == (20, 4) and np.all(np.isfinite(c)) and np.array_equal(c[0], s.teacher[0])
    np.testing.assert_allclose(cmds[0], cmds[1], rtol=0, atol=1e-12)
