"""Chapter 5-7 shapes as pen-tip paths relative to the start point (thesis section 5.2.3; the author's
IJCNN2016 BEE_Simulator_ArmControl_VREP_trajectories-generator_v1-{SQUARE,TRIANGLE,CIRCLE}.ipynb),
metres.

A unit figure is divided by 6 and every sample rounded to 4 decimals (as the author's data is); each side is an independent
minimum-jerk movement at dt = 2 ms. The figure is centred on (0, 0) as the author's data stores it
(``relative=True`` translates it so the first sample is (0, 0), the offset from the pen's start).
- square: 4 sides x 250 samples (0.5 s each) = 1000, side 0.1667 m;
- triangle: 3 sides x 334 samples (MT = 2/3 s, t = arange(0, MT, dt)) = 1002;
- circle: radius 0.0833 m, angle min-jerk 0 -> 2 pi over 2 s (1000 samples), from (+r, 0), CCW.
"""

from __future__ import annotations

import numpy as np

from .trajectories import DT_MS, minimum_jerk, minimum_jerk_segments

SHAPES = ("square", "triangle", "circle")

_SQUARE = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5), (-0.5, -0.5)]
_TRIANGLE = [(-0.5, -0.5), (0.5, -0.5), (0.0, 0.5), (-0.5, -0.5)]


def _corners(unit) -> np.ndarray:
    return np.round(np.asarray(unit, dtype=np.float64) / 6.0, 4)


def shape_path(name: str, dt_ms: float = DT_MS, relative: bool = False) -> np.ndarray:
    """The (n, 2) tip path of shape ``name`` (m), figure-centred or, with ``relative``, from its start."""
    if name == "square":
        p = minimum_jerk_segments(_corners(_SQUARE), 500.0, dt_ms)
    elif name == "triangle":
        p = minimum_jerk_segments(_corners(_TRIANGLE), 2000.0 / 3.0, dt_ms)
    elif name == "circle":
        r = round(1.0 / 12.0, 4)
        ang = minimum_jerk([0.0], [2 * np.pi], 2000.0, dt_ms)[:, 0]
        p = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    else:
        raise ValueError(f"shape={name!r} is not allowed; choose one of {SHAPES}")
    p = np.round(p, 4)
    return p - p[0] if relative else p
