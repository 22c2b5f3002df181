"""Readouts: the membrane low-pass filter over spikes and linear estimators on the filtered states.

Filter (thesis section 5.2.4; the author's IJCNN2016 membrane_lowpass_md.py; tau 30 ms): per neuron a
value ``m`` and the time ``t_last`` of its last spike; on a spike at time t:
``m = m exp(-(t - t_last)/tau) + 1; t_last = t``; read at time t: ``m exp(-(t - t_last)/tau)``.
Step k is at time ``t = k dt`` (ms). A neuron that never spiked reads 0.
We evaluate it recursively, as one multiply per neuron and step: ``x_k = x_(k-1) e + s_k`` with
``e = exp(-dt/tau)`` (:func:`filter_decay`) and ``s_k`` = 1 where the neuron spiked in step k, else 0.
In exact arithmetic this is the formula above; in float64 the two differ by a few units in the last
place (about 1e-13 relative after 1000 steps, tested). Every simulator here (numpy, Brian2, the
native kernel, the SpiNNaker emulator) computes this recursion with the same ``e``, so their states
agree bit for bit when their spikes do.

Readouts follow scikit-learn: hyper-parameters in ``__init__``, learned ``coef_`` (n_out, n_in) and
``intercept_`` (n_out,) as plain arrays, ``fit``/``predict``. The robot command is
``bias + (state . coef + intercept) * range`` (:meth:`LinearReadout.command`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

FILTER_TAU_MS = 30.0
READOUT_MAX = 1e9
"""Largest |coefficient| or |intercept| of a readout (normalised outputs per unit of filtered state; the
project's fitted readouts stay far below 1e3): beyond it the dot product of a few thousand states is no
longer a meaningful number, and 1e308 makes the command infinite."""
SCALE_MAX = 1e6
"""Largest |bias| and |range| of the de-normalisation (and |start| of a closed-loop task): rad for joints,
any plant's own units."""


def filter_decay(dt: float, tau: float = FILTER_TAU_MS) -> float:
    """``exp(-dt/tau)``: the filter's decay over one step of ``dt`` ms (the one double every simulator
    here multiplies by)."""
    dt, tau = float(dt), float(tau)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt} is out of range; allowed (0, inf) ms")
    if not (np.isfinite(tau) and tau > 0):
        raise ValueError(f"tau={tau} is out of range; allowed (0, inf) ms")
    return float(np.exp(-dt / tau))


def filter_states(spikes: np.ndarray, dt: float = 2.0, tau: float = FILTER_TAU_MS) -> np.ndarray:
    """Filtered states (T, N) of a (T, N) spike raster: row k is the read after feeding the spikes of
    steps <= k (``x_k = x_(k-1) e + s_k``, see the module's docstring)."""
    spikes = np.asarray(spikes, dtype=bool)
    if spikes.ndim != 2:
        raise ValueError(f"spikes must be a (steps, neurons) raster, got shape {spikes.shape}")
    T, N = spikes.shape
    f = MembraneFilter(N, dt=dt, tau=tau)
    out = np.empty((T, N))
    for k in range(T):
        out[k] = f.update(spikes[k])
    return out


class MembraneFilter:
    """The same filter, stepwise: ``update(spikes)`` feeds one step's spikes and returns the read."""

    def __init__(self, n: int, *, dt: float, tau: float = FILTER_TAU_MS):
        self.e = filter_decay(dt, tau)
        self.x = np.zeros(n)

    def update(self, spikes: np.ndarray) -> np.ndarray:
        """Feed the (N,) bool spikes of the next step; return the (N,) read after it (a copy)."""
        self.x = self.x * self.e + np.asarray(spikes, dtype=bool)
        return self.x.copy()

    def read(self) -> np.ndarray:
        """(N,) filter value after the last step fed (a copy)."""
        return self.x.copy()


# --------------------------------------------------------------------------------------------------
# estimators


def _shaped_xy(X, y):
    """X (T, n_in) and y (T, n_out) as float64 arrays (a 1-D y becomes one column), shapes checked."""
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"X must be 2-D (samples, features), got shape {X.shape}")
    if y.ndim == 1:
        y = y[:, None]
    if y.shape[0] != X.shape[0]:
        raise ValueError(f"X and y must have the same number of rows, got {X.shape[0]} and {y.shape[0]}")
    return X, y


def _check_finite(X, y) -> None:
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
        raise ValueError("X and y must be finite (no NaN or infinity)")


def _check_xy(X, y):
    X, y = _shaped_xy(X, y)
    _check_finite(X, y)
    return X, y


def _bounded(name: str, value, limit: float) -> np.ndarray:
    """``value`` as a float64 array of real numbers within [-limit, limit], else ``ValueError`` naming it."""
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real (int or float) array, got dtype {a.dtype}")
    a = np.asarray(a, dtype=np.float64)
    if a.size and not (a.min() >= -limit and a.max() <= limit):
        if not np.isfinite(a).all():
            raise ValueError(f"{name} contains NaN or infinity")
        worst = float(a.max() if a.max() > limit else a.min())
        raise ValueError(f"{name} contains {worst:g}, out of range; allowed [{-limit:g}, {limit:g}]")
    return a


class LinearReadout:
    """A fitted linear map states -> normalised outputs, with optional de-normalisation.

    coef_: (n_out, n_in). intercept_: (n_out,), both real, within [-READOUT_MAX, READOUT_MAX] (1e9).
    bias, range: (n_out,) de-normalisation (rad), within [-SCALE_MAX, SCALE_MAX] (1e6). ``ValueError``
    names a value outside (checked by the constructor, :meth:`from_arrays` and the fits)."""

    coef_: np.ndarray
    intercept_: np.ndarray

    def __init__(self, bias: Sequence[float] | None = None, range_: Sequence[float] | None = None):
        self.bias = None if bias is None else _bounded("bias", bias, SCALE_MAX)
        self.range_ = None if range_ is None else _bounded("range_", range_, SCALE_MAX)

    def _set(self, coef, intercept) -> None:
        """Store fitted or given weights, checked."""
        self.coef_ = np.atleast_2d(_bounded("coef", coef, READOUT_MAX))
        self.intercept_ = np.atleast_1d(_bounded("intercept", intercept, READOUT_MAX))
        if self.coef_.ndim != 2 or self.intercept_.ndim != 1:
            raise ValueError(f"coef must be (n_out, n_in) and intercept (n_out,), got {self.coef_.shape} and "
                             f"{self.intercept_.shape}")
        if self.intercept_.shape[0] != self.coef_.shape[0]:
            raise ValueError(f"intercept has {self.intercept_.shape[0]} outputs, coef {self.coef_.shape[0]}")

    @classmethod
    def from_arrays(cls, coef, intercept, bias=None, range_=None) -> "LinearReadout":
        """A readout from stored weights (e.g. the author's pickles)."""
        r = cls(bias, range_)
        r._set(coef, intercept)
        return r

    def predict(self, X) -> np.ndarray:
        """(T, n_in) states -> (T, n_out) normalised outputs."""
        X = np.asarray(X, dtype=np.float64)
        return X @ self.coef_.T + self.intercept_

    def command(self, X) -> np.ndarray:
        """(T, n_in) states -> (T, n_out) de-normalised outputs: bias + predict(X) * range."""
        if self.bias is None or self.range_ is None:
            raise ValueError("this readout has no bias/range; set them to de-normalise")
        return self.bias + self.predict(X) * self.range_

    def score(self, X, y) -> float:
        """Coefficient of determination R^2 of the normalised outputs (uniform average)."""
        from sklearn.metrics import r2_score

        X, y = _check_xy(X, y)
        return float(r2_score(y, self.predict(X)))


class RidgeReadout(LinearReadout):
    """Ridge regression with intercept (chapters 5-7: alpha = 1), multi-output, scikit-learn solver."""

    def __init__(self, alpha: float = 1.0, bias=None, range_=None):
        if not alpha >= 0:
            raise ValueError(f"alpha={alpha} is out of range; allowed [0, inf)")
        super().__init__(bias, range_)
        self.alpha = float(alpha)

    def fit(self, X, y) -> "RidgeReadout":
        """Fit on (T, n_in) states and (T, n_out) normalised targets."""
        from sklearn.linear_model import Ridge

        X, y = _check_xy(X, y)
        m = Ridge(alpha=self.alpha, fit_intercept=True).fit(X, y)
        self._set(m.coef_, m.intercept_)
        return self


class NoisyOLSReadout(LinearReadout):
    """Chapter 3: ordinary least squares with intercept on X + N(0, x_noise) and y + N(0, y_noise)."""

    def __init__(self, x_noise: float = 0.1, y_noise: float = 0.01, seed: int | None = 0,
                 bias=None, range_=None):
        if x_noise < 0 or y_noise < 0:
            raise ValueError(f"x_noise={x_noise}, y_noise={y_noise}: both must be >= 0")
        super().__init__(bias, range_)
        self.x_noise, self.y_noise, self.seed = float(x_noise), float(y_noise), seed

    def fit(self, X, y) -> "NoisyOLSReadout":
        """Fit on (T, n_in) states and (T, n_out) targets with the added noise."""
        from sklearn.linear_model import LinearRegression

        X, y = _check_xy(X, y)
        rng = np.random.default_rng(self.seed)
        Xn = X + rng.normal(0.0, self.x_noise, X.shape)
        yn = y + rng.normal(0.0, self.y_noise, y.shape)
        m = LinearRegression(fit_intercept=True).fit(Xn, yn)
        self._set(m.coef_, m.intercept_)
        return self


def monolithic_design(states: Sequence[np.ndarray]) -> np.ndarray:
    """Concatenate per-liquid state matrices (T, N_k) in liquid order into one (T, sum N_k)."""
    states = [np.asarray(s, dtype=np.float64) for s in states]
    if len({s.shape[0] for s in states}) != 1:
        raise ValueError("every liquid's state matrix must have the same number of rows")
    return np.concatenate(states, axis=1)


def baxter_training_rows(filtered: np.ndarray, theta: np.ndarray, bias: np.ndarray,
                         range_: np.ndarray, overwrite: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Chapters 4-7 training rows of one teacher-forced trial (thesis section 5.2.5; the author's IJCNN2016
    BEE_Simulator_ArmControl_VREP_LSM_LINEAR_REGRESSION.ipynb).

    filtered: (T', N) states after each step (T' >= T - 1); theta: (T, J) teacher joints (rad). Returns X
    (T-1, N) with row 0 all zeros and row i the state after step i, and y = (theta[1:] - bias)/range.
    overwrite: build X in ``filtered`` itself (its row 0 is zeroed and X is its first T-1 rows, a view) when
    it is a writeable C-contiguous float64 array, instead of a new (T-1, N) array: what a training loop
    does with the states of a trial that serve nothing else (the same X, so the same fit, bit for bit)."""
    T = theta.shape[0]
    if (overwrite and isinstance(filtered, np.ndarray) and filtered.dtype == np.float64 and filtered.ndim == 2
            and filtered.flags.c_contiguous and filtered.flags.writeable and filtered.shape[0] >= T - 1):
        X = filtered[:T - 1]
        X[0] = 0.0
    else:
        filtered = np.asarray(filtered, dtype=np.float64)
        X = np.zeros((T - 1, filtered.shape[1]))
        X[1:] = filtered[1:T - 1]
    y = (np.asarray(theta[1:T]) - bias) / range_
    return X, y


class RidgeAccumulator:
    """Ridge regression with intercept from sufficient statistics, fed in batches.

    ``partial_fit(X, y)`` accumulates n, sum X, sum y, X'X, X'y and y'y; ``readout()`` solves
    ``(Xc'Xc + alpha I) B = Xc'yc`` on the centred statistics -- the same estimator as
    scikit-learn's ``Ridge(alpha, fit_intercept=True)`` -- without holding every row in memory
    (chapter 5 trains on 99,900 x 600 rows per liquid, the monolithic readout on 99,900 x 3000).
    """

    def __init__(self, alpha: float = 1.0, min_norm: bool = False):
        if not alpha >= 0:
            raise ValueError(f"alpha={alpha} is out of range; allowed [0, inf)")
        self.alpha = float(alpha)
        self.min_norm = bool(min_norm)
        """min_norm: the minimum-norm solution of the normal equations (numpy's lstsq, as scikit-learn's
        LinearRegression gives it) when they are singular, e.g. ordinary least squares over states with
        neurons that never fire."""
        self.n = 0
        self.sx = self.sy = self.xtx = self.xty = self.yty = None

    def partial_fit(self, X, y) -> "RidgeAccumulator":
        """Add rows X (T, n_in) with targets y (T, n_out)."""
        X, y = _shaped_xy(X, y)
        sx, sy = X.sum(0), y.sum(0)
        if not (np.isfinite(sx).all() and np.isfinite(sy).all()):  # finite column sums: every value is finite
            _check_finite(X, y)  # (names a NaN or an infinity; sums of finite values may overflow)
        if self.n == 0:
            self.sx = np.zeros(X.shape[1])
            self.sy = np.zeros(y.shape[1])
            self.xtx = np.zeros((X.shape[1], X.shape[1]))
            self.xty = np.zeros((X.shape[1], y.shape[1]))
            self.yty = np.zeros(y.shape[1])
        elif X.shape[1] != self.sx.shape[0] or y.shape[1] != self.sy.shape[0]:
            raise ValueError(f"X must have {self.sx.shape[0]} columns and y {self.sy.shape[0]}")
        self.n += X.shape[0]
        self.sx += sx
        self.sy += sy
        self.xtx += X.T @ X
        self.xty += X.T @ y
        self.yty += (y * y).sum(0)
        return self

    def readout(self, bias=None, range_=None) -> tuple[LinearReadout, dict]:
        """The fitted readout and its training fit {n_rows, r2 (per output), rmse (per output)}."""
        if self.n < 2:
            raise ValueError("RidgeAccumulator needs at least 2 rows before readout()")
        mx, my = self.sx / self.n, self.sy / self.n
        cxx = self.xtx - self.n * np.outer(mx, mx)
        cxy = self.xty - self.n * np.outer(mx, my)
        cyy = self.yty - self.n * my * my
        A = cxx + self.alpha * np.eye(cxx.shape[0])
        B = np.linalg.lstsq(A, cxy, rcond=None)[0] if self.min_norm else np.linalg.solve(A, cxy)
        sse = cyy - 2 * np.einsum("io,io->o", B, cxy) + np.einsum("io,ij,jo->o", B, cxx, B)
        sse = np.maximum(sse, 0.0)
        r = LinearReadout.from_arrays(B.T, my - mx @ B, bias, range_)
        with np.errstate(divide="ignore", invalid="ignore"):
            r2 = np.where(cyy > 0, 1.0 - sse / cyy, np.nan)
        return r, {"n_rows": int(self.n), "r2": r2, "rmse": np.sqrt(sse / self.n)}
