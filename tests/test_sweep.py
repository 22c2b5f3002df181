"""Section 8.3's sweep (chapters.sweep): the draws (ranges, a smaller sweep is a prefix of a larger one), a
tiny sweep end to end (training, tests, the confirmation on fresh trials, the report, resuming), and the
analysis on synthetic reservoirs whose cost does or does not depend on a characteristic."""

import json

import numpy as np
import pytest

from chapters.sweep import CHAPTER, outputs
from chapters.sweep.config import DEMO, PARAMETERS, SWEEP, SweepConfig
from chapters.sweep.experiment import AUTHOR, SweepStudy, draw_reservoirs


def test_draws_stay_in_their_ranges_and_a_smaller_sweep_is_a_prefix():
    cfg = SWEEP.replace(reservoirs=200)
    rs = draw_reservoirs(cfg)
    assert [r.index for r in rs] == list(range(200))
    for r in rs:
        assert r.neurons % 60 == 0 and 240 <= r.neurons <= 1200 and np.prod(r.grid) == r.neurons
        assert 0.6 <= r.lam <= 3.0 and 0.25 <= r.c_scale <= 2.5 and 0.25 <= r.w_scale <= 4.0
        assert 0.0 <= r.noise <= 3.0 and 1 <= r.liquids <= 5
        assert max(r.conn().C.values()) <= 1.0
    assert {r.liquids for r in rs} == {1, 2, 3, 4, 5} and len({r.neurons for r in rs}) > 10
    assert draw_reservoirs(cfg.replace(reservoirs=7)) == rs[:7]
    assert draw_reservoirs(cfg.replace(seed=1))[0] != rs[0]
    assert DEMO.reservoirs < SWEEP.reservoirs == 1000 and DEMO.train_trials == SWEEP.train_trials


@pytest.mark.parametrize("kw, msg", [({"neurons_min": 250}, "neurons_min=250 must be a multiple of 60"),
                                     ({"lam_min": 4.0}, "lam_min=4.0 must not exceed lam_max=3.0"),
                                     ({"reservoirs": 2, "confirm_top": 3}, "confirm_top=3 must not exceed"),
                                     ({"noise_max": -1.0}, r"noise_max=-1.0 is out of range; allowed \[0, 100\] nA")])
def test_bad_config_is_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        SweepConfig(**kw)


def test_tiny_sweep_end_to_end(tmp_path):
    cfg = SweepConfig(reservoirs=3, train_trials=2, test_trials=2, steps=60, train_steps=200, neurons_max=240,
                      liquids_max=2, confirm_top=1, confirm_trials=2)
    res = SweepStudy(cfg).run(tmp_path / "r", workers=1, progress=False)
    sweep, confirm = res.parts["sweep"], res.parts["confirm"]
    exp = sweep.experiment
    names = sorted(c.name for c in sweep.tests)
    assert names == ["square-parallel-r-0", "square-parallel-r-1", "square-parallel-r-2", "square-parallel-r-author"]
    n_liq = sum(exp.reservoirs[r].liquids for r in exp.reservoirs)
    assert len(sweep.readouts) == n_liq
    for c, ro in sweep.readouts.items():
        r = c.tag("r")
        assert ro.coef.shape == (4, exp.reservoirs[r if r == AUTHOR else int(r)].neurons)
    for recs in sweep.tests.values():
        assert sorted(recs) == [0, 1]
        assert all(np.isfinite(recs[t]["dtw"]) and recs[t]["dtw"] > 0 for t in recs)
        assert recs[0]["tip"].shape == (7, 3)
    # the confirmation: the sweep's best reservoir and the author's on fresh trials, with the sweep's readouts
    chosen = confirm.experiment.chosen
    assert len(chosen) == 1 and chosen[0] in (0, 1, 2)
    means = {int(c.tag("r")): np.mean([float(v["dtw"]) for v in recs.values()])
             for c, recs in sweep.tests.items() if c.tag("r") != AUTHOR}
    assert means[chosen[0]] == min(means.values())
    assert sorted(c.name for c in confirm.tests) == [f"square-parallel-confirm-{chosen[0]}", "square-parallel-confirm-author"]
    fresh = confirm.tests[next(c for c in confirm.tests if c.tag("confirm") == AUTHOR)]
    old = sweep.tests[next(c for c in sweep.tests if c.tag("r") == AUTHOR)]
    assert fresh[0]["dtw"] != old[0]["dtw"]  # new seeds, not the sweep's trials again
    out = outputs.outputs(res, tmp_path / "fig", figures=True)
    data = json.loads((tmp_path / "fig" / "report.json").read_text())
    assert {e["reservoir"] for e in data["reservoirs"]} == {0, 1, 2, "author"}
    assert set(data["correlations"]) == set(PARAMETERS)
    assert any("lower cost than the author's liquids" in r["quantity"] for r in data["rows"])
    assert data["timing"]["trials_ran_now"] and "projected_seconds" in data["timing"]
    assert data["timing"]["trials_computed"] == {"sweep": n_liq + 4 * 2, "confirm": 2 * 2}
    assert {p.name for p in out.files} >= {"sweep_cost_vs_parameters.png", "sweep_cost_vs_parameters.pdf",
                                          "sweep_best_vs_author.png", "sweep_best_vs_author.pdf", "report.md"}
    # resuming runs nothing and gives the same costs
    again = SweepStudy(cfg).run(tmp_path / "r", workers=1, progress=False)
    assert not again.extras["ran"]
    assert outputs.table(again) == outputs.table(res)
    # and its report still has the time the trials took (from the stores' notes), so the same projection
    outputs.outputs(again, tmp_path / "fig2", figures=False)
    t2 = json.loads((tmp_path / "fig2" / "report.json").read_text())["timing"]
    assert not t2["trials_ran_now"] and t2["projected_seconds"] == data["timing"]["projected_seconds"]


def _synthetic(n, effect, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        e = {"reservoir": i, "neurons": float(60 * rng.integers(4, 21)), "lam": float(rng.uniform(0.6, 3)),
             "c_scale": float(rng.uniform(0.25, 2.5)), "w_scale": float(rng.uniform(0.25, 4)),
             "noise": float(rng.uniform(0, 3)), "liquids": float(rng.integers(1, 6))}
        e["mean_dtw"] = float(np.exp(3.0 - effect * e["liquids"] + 0.2 * rng.standard_normal()))
        e["x"] = [e["neurons"], np.log(e["lam"]), np.log(e["c_scale"]), np.log(e["w_scale"]), e["noise"], e["liquids"]]
        out.append(e)
    return out


def test_analysis_finds_a_real_dependence_and_not_a_made_up_one():
    real = _synthetic(120, effect=0.4)
    corr = outputs.correlations(real)
    assert corr["liquids"]["rho"] < -0.8 and corr["liquids"]["p"] < 1e-6
    assert all(abs(corr[p]["rho"]) < 0.3 for p in PARAMETERS if p != "liquids")
    fit = outputs.fit_models(real, trees=60)
    base = fit["models"]["baseline (training mean)"]
    for name in ("linear with squares (ridge)", "random forest"):
        assert fit["models"][name]["r2"] > 0.7 and fit["models"][name]["mae"] < base["mae"]
    assert max(fit["importances"], key=fit["importances"].get) == "liquids"
    null = outputs.fit_models(_synthetic(120, effect=0.0, seed=1), trees=60)
    assert null["models"]["random forest"]["r2"] < 0.1
    assert "no held-out fit" in outputs.fit_models(real[:5])["note"]


def test_command_line():
    text = CHAPTER.parser().format_help()
    for flag in ("--reservoirs", "--neurons-min", "--lam-max", "--c-scale-min", "--w-scale-max", "--noise-max",
                 "--liquids-max", "--confirm-top", "--scheduler", "--demo"):
        assert flag in text
    assert str(outputs.folder(SWEEP, "sweep")) == "figures/sweep"
    assert str(outputs.folder(DEMO, "demo")) == "figures/sweep/demo"
