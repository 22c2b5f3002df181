import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lsmarm.encoding import (arm2dof_code, arm2dof_index_noise, baxter_code, baxter_index_noise, denormalise,
                             normalisation, normalise)
from lsmarm.readout import (MembraneFilter, NoisyOLSReadout, RidgeReadout, baxter_training_rows,
                            filter_states, monolithic_design)


def test_baxter_code_shape_and_weights(bee_spec):
    code = baxter_code()
    assert code.n_inputs == 600
    proj = code.projection(bee_spec.inhibitory)
    # every input neuron reaches its whole 150-neuron slice, inhibitory targets included
    assert np.all(np.diff(proj.start) == 150)
    u = 150 + 75  # joint 1, input 75
    post = proj.post[proj.start[u]:proj.start[u + 1]]
    w = proj.weight[proj.start[u]:proj.start[u + 1]]
    assert post.min() == 150 and post.max() == 299
    assert w.max() == pytest.approx(105.0) and post[np.argmax(w)] == 225
    assert w[post == 228][0] == pytest.approx(105.0 * np.exp(-9 / 18))


def test_arm2dof_code_targets_only_excitatory(brian_era_spec):
    code = arm2dof_code([-11.93, -2.30], [9.93, 3.35])
    proj = code.projection(brian_era_spec.inhibitory)
    assert not brian_era_spec.inhibitory[proj.post].any()
    u = 2 * 50 + 10  # theta1 group, input 10 -> centre c = 10 * 99/50 = 19.8
    post = proj.post[proj.start[u]:proj.start[u + 1]]
    assert post.min() >= 200 and post.max() < 300


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4))
def test_encoder_round_trip(values):
    code = baxter_code()
    idx = code.indices(np.array([values]))
    back = code.decode(idx)
    # decoding returns the nearest grid point: within half a grid step
    assert np.all(np.abs(back - np.array(values)) <= 1.0 / 149 + 1e-12)
    assert np.array_equal(code.indices(back), idx)


def test_silent_groups_and_errors():
    code = baxter_code()
    idx = code.indices(np.array([[np.nan, 0.0, 1.0, -1.0]]))
    assert idx[0, 0] == -1 and idx[0, 3] == 450 and idx[0, 2] == 449
    with pytest.raises(ValueError, match="4 columns"):
        code.indices(np.zeros((2, 3)))


def test_normalisation_round_trip(rng):
    theta = rng.normal(size=(100, 4))
    bias, r = normalisation(theta)
    assert np.array_equal(bias, theta[1])
    assert np.allclose(denormalise(normalise(theta, bias, r), bias, r), theta)
    with pytest.raises(ValueError, match="range"):
        normalise(theta, bias, np.zeros(4))


def test_index_noise_stays_in_range(rng):
    code = baxter_code()
    idx = code.indices(np.tile([[-1.0, 1.0, 0.0, 0.5]], (500, 1)))
    noisy = baxter_index_noise(idx, code, rng)
    assert np.array_equal(noisy[0], idx[0])
    assert np.all(noisy // 150 == idx // 150)
    assert (noisy != idx).mean() > 0.2
    c3 = arm2dof_code([-1, -1], [1, 1])
    i3 = c3.indices(np.zeros((100, 6)))
    n3 = arm2dof_index_noise(i3, c3, [2, 3], rng)
    assert np.array_equal(n3[:, :2], i3[:, :2]) and np.all(np.abs(n3 - i3) <= 1)


def test_filter_against_closed_form():
    spikes = np.zeros((20, 2), bool)
    spikes[[2, 5], 0] = True
    f = filter_states(spikes, dt=2.0, tau=30.0)
    t = 2.0 * np.arange(20)
    expect = np.where(t >= 4, np.exp(-(t - 4) / 30), 0) + np.where(t >= 10, np.exp(-(t - 10) / 30), 0)
    assert np.allclose(f[:, 0], expect, rtol=1e-13, atol=1e-15)
    assert np.all(f[:, 1] == 0)
    mf = MembraneFilter(2, dt=2.0)
    step = np.array([mf.update(spikes[k]) for k in range(20)])
    assert np.array_equal(step, f)
    assert np.array_equal(mf.read(), f[-1])


def _closed_form(spikes, dt, tau):
    """The filter as the author's code evaluates it (m, t_last, exp of the age; IJCNN2016
    membrane_lowpass_md.py)."""
    T, N = spikes.shape
    m, t_last, out = np.zeros(N), np.full(N, -np.inf), np.empty((T, N))
    for k in range(T):
        t, s = k * dt, spikes[k]
        m[s] = m[s] * np.exp(-(t - t_last[s]) / tau) + 1.0
        t_last[s] = t
        out[k] = np.where(np.isfinite(t_last), m * np.exp(-(t - t_last) / tau), 0.0)
    return out


@pytest.mark.parametrize("dt, rate", [(2.0, 0.2), (0.1, 0.01), (2.0, 0.01)])
def test_recursive_filter_is_the_closed_form(rng, dt, rate):
    # 1000 steps of a 600-neuron raster: the recursion differs from the closed form by rounding only
    spikes = rng.random((1000, 600)) < rate
    f, ref = filter_states(spikes, dt=dt), _closed_form(spikes, dt, 30.0)
    assert np.array_equal(f == 0, ref == 0)
    np.testing.assert_allclose(f, ref, rtol=1e-12, atol=0)


def test_filter_rejects_bad_time_constants():
    with pytest.raises(ValueError, match="tau=0.0 is out of range"):
        MembraneFilter(3, dt=2.0, tau=0.0)
    with pytest.raises(TypeError):
        MembraneFilter(3, 30.0)  # dt is keyword-only: the old (n, tau) call cannot pass as (n, dt)
    with pytest.raises(ValueError, match="dt=-1.0 is out of range"):
        filter_states(np.zeros((2, 3), bool), dt=-1.0)


def test_ridge_and_ols_recover_a_linear_map(rng):
    X = rng.normal(size=(2000, 10))
    W = rng.normal(size=(3, 10))
    y = X @ W.T + 0.5
    r = RidgeReadout(alpha=1e-6).fit(X, y)
    assert np.allclose(r.coef_, W, atol=1e-4) and np.allclose(r.intercept_, 0.5, atol=1e-4)
    o = NoisyOLSReadout(x_noise=0.0, y_noise=0.0).fit(X, y)
    assert np.allclose(o.coef_, W, atol=1e-8)
    r.bias, r.range_ = np.ones(3), 2 * np.ones(3)
    assert np.allclose(r.command(X[:5]), 1 + 2 * r.predict(X[:5]))
    with pytest.raises(ValueError, match="same number of rows"):
        RidgeReadout().fit(X, y[:10])
    with pytest.raises(ValueError, match="alpha"):
        RidgeReadout(alpha=-1)


def test_training_rows_and_monolithic(rng):
    filtered = rng.random((1000, 600))
    theta = rng.random((1000, 4))
    bias, r = theta[1], np.ptp(theta, 0)
    X, y = baxter_training_rows(filtered, theta, bias, r)
    assert X.shape == (999, 600) and y.shape == (999, 4)
    assert np.all(X[0] == 0) and np.array_equal(X[5], filtered[5])
    assert np.allclose(y[0], 0)
    M = monolithic_design([X, 2 * X])
    assert M.shape == (999, 1200) and np.array_equal(M[:, 600:], 2 * X)


def test_training_rows_overwrite_builds_the_same_rows_in_place(rng):
    filtered = rng.random((1000, 600))
    theta = rng.random((1000, 4))
    bias, r = theta[1], np.ptp(theta, 0)
    X, y = baxter_training_rows(filtered, theta, bias, r)
    work = filtered.copy()
    X2, y2 = baxter_training_rows(work, theta, bias, r, overwrite=True)
    assert np.shares_memory(X2, work) and np.array_equal(X2, X) and np.array_equal(y2, y)
    frozen = filtered.copy()
    frozen.flags.writeable = False  # not writeable (or not float64, not contiguous): a new array, as without it
    X3, _ = baxter_training_rows(frozen, theta, bias, r, overwrite=True)
    assert not np.shares_memory(X3, frozen) and np.array_equal(X3, X) and np.array_equal(frozen, filtered)
    X4, _ = baxter_training_rows(filtered.astype(np.float32), theta, bias, r, overwrite=True)
    assert np.array_equal(X4, baxter_training_rows(filtered.astype(np.float32), theta, bias, r)[0])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_ridge_accumulator_refuses_non_finite_rows_and_keeps_its_sums(rng, bad):
    from lsmarm.readout import RidgeAccumulator

    X, y = rng.random((50, 6)), rng.random((50, 2))
    acc = RidgeAccumulator(1.0).partial_fit(X, y)
    before = acc.xtx.copy(), acc.sx.copy(), acc.n
    for Xb, yb in ((X.copy(), y), (X, y.copy())):
        (Xb if Xb is not X else yb)[7, 1] = bad
        with pytest.raises(ValueError, match="finite"):
            acc.partial_fit(Xb, yb)
    mixed = X.copy()
    mixed[3, 2], mixed[9, 2] = np.inf, -np.inf  # a column summing to NaN, not to an infinity
    with pytest.raises(ValueError, match="finite"):
        acc.partial_fit(mixed, y)
    assert np.array_equal(acc.xtx, before[0]) and np.array_equal(acc.sx, before[1]) and acc.n == before[2]
    huge = np.full((4, 6), 1e308)  # finite values whose sums overflow: accepted, as every value is finite
    with np.errstate(over="ignore", invalid="ignore"):
        acc.partial_fit(huge, y[:4])
    assert np.isinf(acc.sx).all()


def test_ridge_accumulator_equals_sklearn(rng):
    from sklearn.linear_model import Ridge

    from lsmarm.readout import RidgeAccumulator

    X = rng.random((3000, 40))
    y = X @ rng.normal(size=(40, 4)) + rng.normal(0, 0.1, (3000, 4))
    acc = RidgeAccumulator(alpha=1.0)
    for k in range(0, 3000, 700):
        acc.partial_fit(X[k:k + 700], y[k:k + 700])
    r, fit = acc.readout()
    ref = Ridge(alpha=1.0).fit(X, y)
    assert np.allclose(r.coef_, ref.coef_, atol=1e-8) and np.allclose(r.intercept_, ref.intercept_, atol=1e-8)
    r2 = 1 - ((y - ref.predict(X)) ** 2).sum(0) / ((y - y.mean(0)) ** 2).sum(0)
    assert np.allclose(fit["r2"], r2, atol=1e-8)
