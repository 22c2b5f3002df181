"""The reporting standard (chapters/reporting.py) on hand-computed cases: verdicts inside, outside and
undefined, prediction intervals that respect the quantity's range, comparisons, counts, contradictions."""

import json

import numpy as np
import pytest
from scipy import stats

from chapters import reporting as R


def test_verdict_for_inside_outside_and_undefined():
    assert R.verdict_for(5.0, (4.0, 6.0), 50.0) == "consistent (thesis at percentile 50.0)"
    assert R.verdict_for(4.0, (4.0, 6.0), 2.5).startswith("consistent")  # the ends belong to the interval
    assert R.verdict_for(7.0, (4.0, 6.0), 100.0) == "ours lower (thesis at percentile 100.0)"
    assert R.verdict_for(3.0, (4.0, 6.0), 0.0) == "ours higher (thesis at percentile 0.0)"
    assert R.verdict_for(float("nan"), (4.0, 6.0), 50.0) == "n/a (undefined)"


def test_percentile_counts_ties_half():
    assert R.percentile_of(2.0, np.array([1.0, 2.0, 3.0, 4.0])) == pytest.approx(37.5)
    assert R.percentile_of(0.0, np.array([1.0, 2.0])) == 0.0
    assert R.percentile_of(9.0, np.array([1.0, 2.0])) == 100.0


def test_predictive_subsamples_without_replacement():
    large = np.arange(100, dtype=float)
    d = R.predictive(large, 10, lambda v: len(set(v.tolist())), n_resamples=200)
    assert d.min() == 10  # 10 of 100 (N >= 10 n): without replacement, never a trial twice
    # N < 10 n: bootstrap, with replacement (repeats happen)
    b = R.predictive(large, 60, lambda v: len(set(v.tolist())), n_resamples=200)
    assert b.max() < 60
    with pytest.raises(ValueError, match="at least 2"):
        R.predictive([1.0], 1)


def test_prediction_interval_respects_the_range_of_a_cost():
    """Costs are >= 0: a t interval of bimodal costs can go negative, a resampled one cannot."""
    large = np.array([5.0] * 90 + [200.0] * 10)
    sample = np.r_[[5.0] * 9, [200.0]]
    t_low = sample.mean() - stats.t.ppf(0.975, 9) * sample.std(ddof=1) / np.sqrt(10)
    row = R.statistic_row("cost", 8.0, sample, large, unit="m")
    assert row.interval[0] >= 5.0 and row.interval[1] <= 200.0
    assert t_low < 0  # the t interval of this sample goes below zero
    # a mean of 10 trials each 5 or 200 takes the values 5 + 19.5 k
    assert ((np.array(row.interval) - 5.0) / 19.5) == pytest.approx(np.round((np.array(row.interval) - 5.0) / 19.5))


def test_statistic_row_verdicts_can_fail_both_ways():
    rng = np.random.default_rng(0)
    large = rng.normal(10.0, 1.0, 200)
    sample = large[:10]
    inside = R.statistic_row("x", 10.0, sample, large)
    assert inside.verdict.startswith("consistent") and 20 < inside.percentile < 80
    lo, hi = inside.interval
    # the mean of 10 N(10, 1): sd 0.32, so the 95 % interval is about 10 +- 0.62
    assert 9.2 < lo < 9.6 and 10.4 < hi < 10.8
    assert R.statistic_row("x", 12.0, sample, large).verdict.startswith("ours lower")
    assert R.statistic_row("x", 8.0, sample, large).verdict.startswith("ours higher")
    assert R.statistic_row("x", 8.0, sample, None).verdict == "n/a (no large run)"
    assert inside.ours == pytest.approx(sample.mean()) and inside.median == pytest.approx(np.median(sample))
    assert inside.n == 10 and inside.N == 200


def test_statistic_row_judges_each_reading_of_a_contradiction():
    rng = np.random.default_rng(1)
    large = rng.uniform(0.3, 0.6, 100)  # the max of 10: 95 % in about [0.51, 0.60]
    r = R.statistic_row("Z max-delta", {"text": 2.10, "caption": 0.55}, large[:10], large, stat=np.max, unit="mm")
    assert "text 2.1: ours lower" in r.verdict and "caption 0.55: consistent" in r.verdict
    assert set(r.extra["readings"]) == {"text", "caption"}


def test_success_fraction_is_reported_with_its_definition():
    large = np.array([5.0] * 80 + [100.0] * 20)
    r = R.statistic_row("cost", 8.0, large[:10], large, success=(20.0, "good: raw DTW under 20 m"))
    assert r.extra["success_fraction"] == pytest.approx(0.8)
    assert "good: raw DTW under 20 m: 80 % of 100 trials" in R.table([r])


def test_count_row():
    large = np.array([True] * 10 + [False] * 90)  # 10 % rate: in 10 trials 0-3 good is typical
    r = R.count_row("serial triangle resembles the shape", 1, large[:10], large, "raw DTW under 20 m")
    assert r.kind == "claim" and r.verdict.startswith("consistent")
    assert R.count_row("all good", 10, large[:10], large, "raw DTW under 20 m").verdict.startswith("ours lower")
    assert r.extra["large_fraction"] == pytest.approx(0.1)


def test_comparison_row_direction_and_significance():
    rng = np.random.default_rng(2)
    a, b = rng.normal(10, 2, 30), rng.normal(20, 2, 30)
    r = R.comparison_row("parallel vs serial", a, b, "a < b")
    assert r.verdict.startswith("reproduced:") and r.kind == "comparison" and r.conclusion
    w = stats.ttest_ind(a, b, equal_var=False)
    assert r.extra["comparison"]["t"] == pytest.approx(w.statistic)
    assert r.extra["comparison"]["p_welch"] == pytest.approx(w.pvalue)
    assert r.extra["comparison"]["p_rank"] == pytest.approx(stats.mannwhitneyu(a, b).pvalue)
    assert r.interval[0] < a.mean() - b.mean() < r.interval[1] < 0
    assert R.comparison_row("x", b, a, "a < b").verdict.startswith("not reproduced")
    near = rng.normal(10.5, 2, 30)
    assert R.comparison_row("x", a, near, "a < b").verdict.startswith(("direction only", "not reproduced"))
    assert R.comparison_row("x", a, a + 0.01 * rng.normal(size=30), "a = b").verdict.startswith("reproduced (no")
    with pytest.raises(ValueError, match="thesis_direction"):
        R.comparison_row("x", a, b, "a << b")


def test_claim_row_and_report_files(tmp_path):
    rows = [R.claim_row("six times better", "more than six times", 6.5, True, "mean over shapes of serial/parallel"),
            R.claim_row("undefined", "x", None, None, "no data")]
    assert rows[0].verdict == "holds" and rows[1].verdict == "n/a (undefined)"
    md, js = R.write_report(tmp_path, "T", {"machine": "test"}, rows)
    data = json.loads(js.read_text())
    assert {"quantity", "thesis", "ours", "median", "interval", "percentile", "verdict"} <= set(data["rows"][0])
    assert "| six times better" in md.read_text()
    smd, sjs = R.write_seed_table(tmp_path, "T", {0: rows[:1], 1: [R.claim_row("six times better", "x", 3.0, False, "d")]})
    s = json.loads(sjs.read_text())
    assert s["conclusions"][0]["every_seed"] is False
    assert "| six times better | holds | does not hold | no |" in smd.read_text()


def test_paired_equivalence_on_hand_cases():
    from chapters.reporting import equivalence_row, hodges_lehmann, paired_equivalence, wilson_interval

    x = np.linspace(10.0, 30.0, 30)
    e = paired_equivalence(x, x * 1.02)  # every ratio 1.02: well inside +-10 %
    assert e.equivalent and abs(e.ratio - 1.02) < 1e-12 and e.p_tost < 1e-6
    assert not paired_equivalence(x, x * 1.2).equivalent  # every ratio 1.2: outside
    assert not paired_equivalence(x[:3], x[:3]).equivalent  # 3 pairs: the signed-rank p cannot go below 1/8
    # robust: 3 of 30 pairs far off do not move the verdict
    y = x * 1.01
    y[:3] *= 5.0
    assert paired_equivalence(x, y).equivalent
    # Walsh averages of 1, 2, 10: 1, 1.5, 5.5, 2, 6, 10; sorted 1, 1.5, 2, 5.5, 6, 10 -> median 3.75
    assert hodges_lehmann([1.0, 2.0, 10.0]) == 3.75
    lo, hi = wilson_interval(5, 100)  # the roots q of (0.05 - q)^2 = z^2 q (1 - q) / 100, z = 1.95996
    assert lo == pytest.approx(0.02154, abs=1e-4) and hi == pytest.approx(0.11175, abs=1e-4)
    r = equivalence_row("q", x, x * 1.02)
    assert r.verdict.startswith("equivalent within +-10 %") and r.kind == "comparison"
    with pytest.raises(ValueError, match="margin"):
        paired_equivalence(x, x, margin=1.5)
