"""Offscreen rendering of the MuJoCo scenes, with an ink trace (a tip path drawn on the table).

Backends: EGL first, then OSMesa (or only the one named by the environment variable MUJOCO_GL). A
backend is probed once per process in a subprocess, so a failing EGL cannot poison PyOpenGL's platform
choice for the OSMesa fallback. Debian packages: ``libegl1 libegl-mesa0`` (EGL, with Mesa's
``libgl1-mesa-dri`` for software rendering) or ``libosmesa6`` (OSMesa). Without any, rendering raises
``RenderingUnavailable`` (a RuntimeError) with that advice; ``available()`` tells beforehand.
"""

from __future__ import annotations

import os
import subprocess
import sys
from functools import lru_cache

import numpy as np

BACKENDS = ("egl", "osmesa")
DEBIAN_PACKAGES = {"egl": "libegl1 libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6"}


class RenderingUnavailable(RuntimeError):
    """No working offscreen OpenGL backend (EGL or OSMesa) in this environment."""


_PROBE = """
import os, sys
os.environ["MUJOCO_GL"] = sys.argv[1]
os.environ["PYOPENGL_PLATFORM"] = sys.argv[1]
import importlib
ctx = importlib.import_module("mujoco." + sys.argv[1]).GLContext(16, 16)
ctx.make_current()
import mujoco
m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
c = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
c.free(); ctx.free()
print("ok")
"""


@lru_cache(maxsize=None)
def _probe(backend: str) -> str | None:
    """None if ``backend`` works (checked in a subprocess), else the error text."""
    env = dict(os.environ)
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE, backend], capture_output=True, text=True,
                             timeout=120, env=env)
    except (OSError, subprocess.TimeoutExpired) as err:
        return str(err)
    if res.returncode == 0 and res.stdout.strip().endswith("ok"):
        return None
    lines = (res.stderr or res.stdout).strip().splitlines()
    return lines[-1] if lines else f"exit code {res.returncode}"


def _candidates() -> tuple[str, ...]:
    env = os.environ.get("MUJOCO_GL", "").strip().lower()
    if env in BACKENDS:
        return (env,)
    return BACKENDS


@lru_cache(maxsize=1)
def backend() -> str:
    """The offscreen backend this process renders with ("egl" or "osmesa"); raises RenderingUnavailable."""
    errors = {}
    for b in _candidates():
        err = _probe(b)
        if err is None:
            return b
        errors[b] = err
    advice = "; ".join(f"{b}: {e} (Debian: apt-get install {DEBIAN_PACKAGES[b]})" for b, e in errors.items())
    raise RenderingUnavailable(f"no offscreen OpenGL backend works: {advice}")


def available() -> bool:
    """True if offscreen rendering works here."""
    try:
        backend()
    except RenderingUnavailable:
        return False
    return True


def _gl_context(width: int, height: int):
    b = backend()
    current = os.environ.get("PYOPENGL_PLATFORM")
    if current and current.lower() != b:
        raise RenderingUnavailable(f"PYOPENGL_PLATFORM={current!r} is set but the working backend is {b!r}")
    try:
        import importlib
        mod = importlib.import_module(f"mujoco.{b}")
        ctx = mod.GLContext(width, height)
    except Exception as err:  # pragma: no cover - depends on the machine
        raise RenderingUnavailable(f"could not create a {b} context in this process: {err}") from err
    ctx.make_current()
    return ctx


def ink_segments(path_xyz, width_m: float = 0.002) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Consecutive (start, end, radius) segments of a path (n, 3) m for drawing, zero-length ones dropped."""
    p = np.asarray(path_xyz, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"path_xyz must be (n, 3) m, got shape {p.shape}")
    keep = np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-7
    return [(p[i], p[i + 1], width_m / 2) for i in np.flatnonzero(keep)]


def render(model, data, width: int = 640, height: int = 480, lookat=(-0.3, 0.25, 0.8),
           distance: float = 1.9, azimuth: float = -120.0, elevation: float = -30.0,
           ink=None, ink_rgba=(0.05, 0.1, 0.6, 1.0), ink_width_m: float = 0.003,
           extra_paths=()) -> np.ndarray:
    """RGB image (height, width, 3) uint8 of ``data`` on ``model`` seen by a free camera.

    lookat (3,) m, distance m, azimuth and elevation in degrees. ink: (n, 3) m path drawn as capsules
    (the pen's trace); extra_paths: iterable of ((n, 3) path, rgba) drawn the same way (e.g. the target).
    Raises RenderingUnavailable when no offscreen backend works."""
    import mujoco
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise ValueError(f"width={width} and height={height} must be >= 1 pixel")
    if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
        raise ValueError(f"{width} x {height} exceeds the model's offscreen buffer "
                         f"{model.vis.global_.offwidth} x {model.vis.global_.offheight}")
    paths = []
    if ink is not None:
        paths.append((np.asarray(ink), ink_rgba))
    paths.extend((np.asarray(p), rgba) for p, rgba in extra_paths)
    n_extra = sum(len(p) for p, _ in paths)
    ctx = _gl_context(width, height)
    try:
        scene = mujoco.MjvScene(model, maxgeom=2000 + n_extra)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = lookat
        cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
        opt = mujoco.MjvOption()
        mujoco.mjv_updateScene(model, data, opt, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
        for p, rgba in paths:
            for a, b, r in ink_segments(p, ink_width_m):
                if scene.ngeom >= scene.maxgeom:
                    break
                g = scene.geoms[scene.ngeom]
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                                    np.asarray(rgba, dtype=np.float32))
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, r, a, b)
                scene.ngeom += 1
        mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        try:
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, mjr)
            rect = mujoco.MjrRect(0, 0, width, height)
            mujoco.mjr_render(rect, scene, mjr)
            rgb = np.empty((height, width, 3), dtype=np.uint8)
            mujoco.mjr_readPixels(rgb, None, rect, mjr)
        finally:
            mjr.free()
    finally:
        ctx.free()
    return np.flipud(rgb).copy()


def render_baxter(joints, ink=None, width: int = 640, height: int = 480, model=None, **camera) -> np.ndarray:
    """RGB image (height, width, 3) uint8 of the Baxter scene at ``joints`` ((4,) S0, S1, E1, W1 or (7,)
    SDK order, rad), optionally with an ink trace ``ink`` (n, 3) m on the table; camera keywords as
    ``render``. Raises RenderingUnavailable when no offscreen backend works."""
    import mujoco
    from . import baxter
    model = baxter.load_scene() if model is None else model
    data = mujoco.MjData(model)
    data.qpos[:7] = baxter.as_sdk_joints(joints)
    mujoco.mj_forward(model, data)
    return render(model, data, width, height, ink=ink, **camera)


def render_planar(q, width: int = 480, height: int = 480, model=None, ink=None) -> np.ndarray:
    """RGB image of the planar arm at joints ``q`` (2,) rad seen from above, optional hand path ink (n, 2) m."""
    import mujoco
    from . import planar2dof
    model = planar2dof.load_model() if model is None else model
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(q, dtype=np.float64)
    mujoco.mj_forward(model, data)
    ink3 = None if ink is None else np.column_stack([np.asarray(ink), np.zeros(len(ink))])
    return render(model, data, width, height, lookat=(0.0, 0.3, 0.0), distance=2.4, azimuth=90.0,
                  elevation=-90.0, ink=ink3, ink_width_m=0.01)
