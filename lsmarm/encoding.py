"""Population codes that turn joint angles (and targets, torques) into input spikes onto a liquid.

A code has ``G`` groups of ``M`` virtual input neurons; at each step exactly one neuron per group
fires, the one whose grid value is nearest the group's value (``argmin |grid - value|``, first on
ties), or none (index -1) when the group is silent. Input neuron ``ic`` of group ``g`` projects to
the liquid slice ``[g*S, g*S + S)`` with weight ``A exp(-(j - c)^2 / (2 sigma^2))`` for ``j`` the
index within the slice and ``c = ic * center_scale``.

- :func:`baxter_code`: chapters 4-7, 4 joints x 150 inputs on linspace(-1, 1, 150) of the normalised
  joint ``(theta - bias)/range``, slices of 150 (inhibitory targets included), A = 105 nA, sigma 3.
- :func:`arm2dof_code`: chapter 3, 6 groups x 50 (x_dest, y_dest, theta1, theta2, tau1, tau2),
  slices of 100, excitatory targets only, A = 70 nA, sigma 3, ``c = ic * 99/50``.

Units: weights nA; angles rad; positions m; torques N m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class InputProjection:
    """Input neurons onto a liquid, grouped by input neuron (CSR).

    n_inputs: number of virtual input neurons. start: (n_inputs + 1,) offsets; the targets of
    input ``u`` are ``post[start[u]:start[u+1]]`` with ``weight[...]`` (nA, added to ``ie``).
    """

    n_inputs: int
    start: np.ndarray
    post: np.ndarray
    weight: np.ndarray

    def dense(self, n_neurons: int) -> np.ndarray:
        """(n_inputs, n_neurons) weight matrix (nA)."""
        w = np.zeros((self.n_inputs, n_neurons))
        for u in range(self.n_inputs):
            s = slice(self.start[u], self.start[u + 1])
            np.add.at(w[u], self.post[s], self.weight[s])
        return w

    def current(self, active: np.ndarray, n_neurons: int) -> np.ndarray:
        """(T, n_neurons) external input current (nA) for per-step active input indices (T, G),
        global input indices, -1 = silent. The reference used by the tests and slow steppers."""
        active = np.atleast_2d(np.asarray(active, dtype=np.int64))
        dense = self.dense(n_neurons)
        out = np.zeros((active.shape[0], n_neurons))
        for g in range(active.shape[1]):
            a = active[:, g]
            on = a >= 0
            out[on] += dense[a[on]]
        return out


@dataclass(frozen=True)
class PopulationCode:
    """A population code of ``len(grids)`` groups; see the module docstring.

    grids: one increasing grid per group (its values in the group's units). slice_size: liquid
    neurons per group slice. amplitude: peak weight (nA). sigma: receptive-field width (liquid
    indices). center_scale: c = ic * center_scale. excitatory_only: project only to E neurons.
    """

    grids: tuple
    slice_size: int
    amplitude: float
    sigma: float = 3.0
    center_scale: float = 1.0
    excitatory_only: bool = False
    names: tuple = field(default=())

    @property
    def n_groups(self) -> int:
        """Number of groups G."""
        return len(self.grids)

    @property
    def group_size(self) -> int:
        """Input neurons per group M (all groups have the same size)."""
        return len(self.grids[0])

    @property
    def n_inputs(self) -> int:
        """Total virtual input neurons G * M."""
        return self.n_groups * self.group_size

    def grid_table(self) -> np.ndarray:
        """(G, M) float64: every group's grid, one row each (what the closed loops encode on)."""
        return np.array([np.asarray(g, dtype=np.float64) for g in self.grids])

    def projection(self, inhibitory: np.ndarray) -> InputProjection:
        """The input projection onto a liquid with the given (N,) inhibitory mask."""
        n = len(inhibitory)
        if self.n_groups * self.slice_size > n:
            raise ValueError(f"the code needs {self.n_groups * self.slice_size} liquid neurons, the liquid has {n}")
        m = self.group_size
        j = np.arange(self.slice_size)
        starts, posts, weights = [0], [], []
        for g in range(self.n_groups):
            targets = g * self.slice_size + j
            keep = ~inhibitory[targets] if self.excitatory_only else np.ones(self.slice_size, bool)
            for ic in range(m):
                c = ic * self.center_scale
                w = self.amplitude * np.exp(-((j - c) ** 2) / (2.0 * self.sigma ** 2))
                posts.append(targets[keep])
                weights.append(w[keep])
                starts.append(starts[-1] + int(keep.sum()))
        return InputProjection(self.n_inputs, np.array(starts, dtype=np.int64),
                               np.concatenate(posts).astype(np.int64), np.concatenate(weights))

    def indices(self, values: np.ndarray) -> np.ndarray:
        """(T, G) values -> (T, G) global input indices of the nearest grid points; NaN -> -1 (silent)."""
        values = np.atleast_2d(np.asarray(values, dtype=np.float64))
        if values.shape[-1] != self.n_groups:
            raise ValueError(f"values must have {self.n_groups} columns (one per group), got {values.shape[-1]}")
        out = np.empty(values.shape, dtype=np.int64)
        for g, grid in enumerate(self.grids):
            v = values[:, g]
            local = np.argmin(np.abs(np.asarray(grid)[None, :] - np.nan_to_num(v)[:, None]), axis=1)
            out[:, g] = np.where(np.isnan(v), -1, g * self.group_size + local)
        return out

    def decode(self, indices: np.ndarray) -> np.ndarray:
        """(T, G) global input indices -> grid values; -1 -> NaN (the inverse of :meth:`indices`)."""
        indices = np.atleast_2d(np.asarray(indices, dtype=np.int64))
        out = np.full(indices.shape, np.nan)
        for g, grid in enumerate(self.grids):
            idx = indices[:, g]
            on = idx >= 0
            out[on, g] = np.asarray(grid)[idx[on] - g * self.group_size]
        return out


def baxter_code(n_joints: int = 4, n_per_joint: int = 150, amplitude: float = 105.0,
                sigma: float = 3.0) -> PopulationCode:
    """Chapters 4-7 code: normalised joints on linspace(-1, 1, 150) into 150-neuron slices, 105 nA."""
    grid = np.linspace(-1.0, 1.0, n_per_joint)
    return PopulationCode(grids=tuple(grid for _ in range(n_joints)), slice_size=n_per_joint,
                          amplitude=amplitude, sigma=sigma, center_scale=1.0, excitatory_only=False,
                          names=("S0", "S1", "E1", "W1")[:n_joints])


def arm2dof_code(torque_min: Sequence[float], torque_max: Sequence[float], n_per_group: int = 50,
                 amplitude: float = 70.0, sigma: float = 3.0) -> PopulationCode:
    """Chapter 3 code: (x_dest, y_dest, theta1, theta2, tau1, tau2) x 50 into E neurons of 100-slices.

    torque_min / torque_max: (2,) N m, the range of all training torques."""
    grids = (np.linspace(-1, 1, n_per_group), np.linspace(-1, 1, n_per_group),
             np.linspace(-np.pi / 6, np.pi, n_per_group), np.linspace(0, np.pi, n_per_group),
             np.linspace(torque_min[0], torque_max[0], n_per_group),
             np.linspace(torque_min[1], torque_max[1], n_per_group))
    return PopulationCode(grids=grids, slice_size=100, amplitude=amplitude, sigma=sigma,
                          center_scale=99.0 / n_per_group, excitatory_only=True,
                          names=("x_dest", "y_dest", "theta1", "theta2", "tau1", "tau2"))


# ----- normalisation -----


def normalisation(theta: np.ndarray, bias_index: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Chapters 4-7 bias and range of a (T, J) joint trajectory (rad): bias = theta[1], range = ptp."""
    theta = np.asarray(theta, dtype=np.float64)
    return theta[bias_index].copy(), np.ptp(theta, axis=0)


def normalise(theta: np.ndarray, bias: np.ndarray, span: np.ndarray) -> np.ndarray:
    """(theta - bias) / range (dimensionless)."""
    span = np.asarray(span, dtype=np.float64)
    if np.any(span <= 0):
        raise ValueError(f"range must be > 0 for every joint, got {span}")
    return (np.asarray(theta) - bias) / span


def denormalise(value: np.ndarray, bias: np.ndarray, span: np.ndarray) -> np.ndarray:
    """bias + value * range (rad)."""
    return np.asarray(bias) + np.asarray(value) * np.asarray(span)


# ----- training index noise -----


def baxter_index_noise(indices: np.ndarray, code: PopulationCode, rng: np.random.Generator) -> np.ndarray:
    """Chapters 4-7 training noise: from the second step, index += int(N(0, 1)) per group, applied only
    where the result stays inside the group (the author's IJCNN2016
    BEE_Simulator_ArmControl_VREP_LSM_DATA-GENERATOR.ipynb)."""
    out = np.array(indices, dtype=np.int64, copy=True)
    shift = np.trunc(rng.standard_normal(out.shape)).astype(np.int64)
    shift[0] = 0
    m = code.group_size
    local = out % m
    ok = (out >= 0) & (local + shift >= 0) & (local + shift < m)
    out[ok] += shift[ok]
    return out


def arm2dof_index_noise(indices: np.ndarray, code: PopulationCode, groups: Sequence[int],
                        rng: np.random.Generator) -> np.ndarray:
    """Chapter 3 training noise: randint(-1, 2) added to the index of the given noisy groups, kept
    inside the group."""
    out = np.array(indices, dtype=np.int64, copy=True)
    m = code.group_size
    for g in groups:
        col = out[:, g]
        on = col >= 0
        local = np.clip(col - g * m + rng.integers(-1, 2, col.shape), 0, m - 1)
        out[:, g] = np.where(on, g * m + local, -1)
    return out
