"""Issue 4 part 4: with independent noise (each backend's own generator, disjoint seeds), 20
closed-loop square trials per backend give indistinguishable mean firing rates, ISI CVs and DTW
costs: two-sample KS p > 0.01 (effect sizes printed and attached to the test report)."""

from __future__ import annotations

import numpy as np
import pytest

from lsmarm import equivalence as eq

from .conftest import cached, require

METRICS = ("rate_hz", "isi_cv", "dtw_m")


def stats(backend):
    require(backend)
    return cached((backend, "stats"), lambda: eq.independent_statistics(backend, trials=20))


@pytest.mark.parametrize("metric", METRICS)
def test_independent_noise_statistics_indistinguishable(backend_pair, metric, record_property):
    a_name, b_name = backend_pair
    a, b = stats(a_name)[metric], stats(b_name)[metric]
    assert a.shape == b.shape == (20,)
    assert np.all(np.isfinite(a)) and np.all(np.isfinite(b))
    r = eq.ks_compare(a, b)
    record_property(f"{metric}_ks", r)
    print(f"{metric}: {a_name} {r['mean_a']:.4g} +- {r['sd_a']:.3g}, {b_name} {r['mean_b']:.4g} +- {r['sd_b']:.3g}; "
          f"KS D {r['D']:.3f} p {r['p']:.3g}; Cohen's d {r['cohen_d']:.3f}")
    assert r["p"] > eq.KS_ALPHA, f"{metric}: KS p = {r['p']:.3g} <= 0.01 ({r})"


def test_independent_noise_trials_really_differ(backend):
    """Independent noise must give different trials (otherwise part 4 would test nothing)."""
    s = stats(backend)
    assert np.unique(np.round(s["dtw_m"], 9)).size == 20
