"""Minimum-jerk movements (thesis sections 3.2.2 and 5.2.3, after Flash and Hogan 1985; the author's
IJCNN2017 simulation_2DoF_Arm_physics.py). Positions in m, times in ms."""

from __future__ import annotations

import numpy as np

DT_MS = 2.0

ARM_LINES = {
    1: ((0.75, 0.25), (0.0, 0.5)),
    2: ((0.25, 0.60), (-0.25, 0.60)),  # the thesis text says y = 0.65; the code used 0.60
    3: ((-0.10, 0.75), (-0.10, 0.25)),
    4: ((-0.75, 0.50), (-0.40, 0.0)),
}
"""Chapter 3 lines: start and end (x, y) in m, shoulder at the origin."""


def _check_mt(mt_ms: float, dt_ms: float) -> None:
    if not (mt_ms > 0 and dt_ms > 0 and mt_ms >= dt_ms):
        raise ValueError(f"movement time {mt_ms} ms must be >= dt {dt_ms} ms > 0")


def minimum_jerk(x0, xf, mt_ms: float, dt_ms: float = DT_MS) -> np.ndarray:
    """x(t) = x0 + (xf - x0)(10 s^3 - 15 s^4 + 6 s^5), s = t/MT, t = arange(0, MT, dt) (s < 1).

    x0, xf: (d,) start and end. Returns (n, d) with n = len(arange(0, MT, dt))."""
    _check_mt(mt_ms, dt_ms)
    x0 = np.atleast_1d(np.asarray(x0, dtype=np.float64))
    xf = np.atleast_1d(np.asarray(xf, dtype=np.float64))
    s = np.arange(0.0, mt_ms, dt_ms) / mt_ms
    prof = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    return x0 + (xf - x0) * prof[:, None]


def minimum_jerk_segments(points, mt_ms: float, dt_ms: float = DT_MS) -> np.ndarray:
    """Each straight segment between consecutive ``points`` an independent minimum-jerk movement
    (zero velocity at corners), concatenated: (len(points) - 1) * n samples."""
    points = np.asarray(points, dtype=np.float64)
    return np.concatenate([minimum_jerk(points[i], points[i + 1], mt_ms, dt_ms)
                           for i in range(len(points) - 1)])


def arm_line(number: int, mt_ms: float = 500.0, dt_ms: float = DT_MS) -> np.ndarray:
    """Chapter 3 line ``number`` (1-4) as (n, 2) hand positions (m); 0.5 s = 250 samples."""
    if number not in ARM_LINES:
        raise ValueError(f"number={number} is out of range; allowed {sorted(ARM_LINES)}")
    a, b = ARM_LINES[number]
    return minimum_jerk(a, b, mt_ms, dt_ms)


def baxter_line(number: int, mt_ms: float = 500.0, dt_ms: float = DT_MS) -> np.ndarray:
    """Chapter 4 line: the chapter-3 line divided by 3, relative to its start point, (n, 2) m."""
    p = arm_line(number, mt_ms, dt_ms) / 3.0
    return p - p[0]
