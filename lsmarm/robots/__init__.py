"""Robots: the chapter-3 planar 2-DOF arm and Baxter's left arm with a pen over a table, in MuJoCo.

- ``lsmarm.robots.planar2dof``: analytic model (M, C, inverse/forward dynamics, RK4), MuJoCo model,
  kinematics and the chapter-3 teacher data (thesis sections 3.2.1-3.2.2).
- ``lsmarm.robots.baxter``: pen-tip kinematics, IK, teacher joint trajectories of the lines and shapes,
  comparison with the author's V-REP trajectories, position-mode replay, SDK playback export.
- ``lsmarm.robots.render``: offscreen images (EGL, falling back to OSMesa) with an ink trace.

The MJCF files are package data under ``lsmarm/robots/assets``.
"""

from . import baxter, planar2dof

__all__ = ["baxter", "planar2dof"]
