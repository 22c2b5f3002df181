"""Robots: the chapter-3 planar arm and Baxter's left arm (issue 5). The author-data tests use the
shared ``author_data`` fixture (tests/conftest.py; LSMARM_AUTHOR_DATA)."""

from __future__ import annotations

from importlib import resources

import mujoco
import numpy as np
import pytest

from lsmarm.metrics import nce
from lsmarm.robots import baxter, planar2dof as p2
from lsmarm.tasks import ARM_LINES, SHAPES, baxter_line, shape_path


# ------------------------------------------------------------------------------ planar arm


def test_assets_are_package_data():
    root = resources.files("lsmarm.robots") / "assets"
    for f in ("planar2dof/planar2dof.xml", "baxter/baxter_left_arm.xml", "baxter/scene.xml"):
        assert (root / f).is_file(), f


def test_planar_mujoco_mass_matrix_matches_analytic():
    model = p2.load_model()
    data = mujoco.MjData(model)
    assert np.allclose(model.opt.gravity, 0) and np.all(model.dof_damping == 0)
    for q in ([0.0, 0.0], [0.3, 1.2], [-0.5, 3.0], [2.0, 0.1]):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        full = np.zeros((2, 2))
        try:                                           # MuJoCo >= 3.5 signature
            mujoco.mj_fullM(model, data, full)
        except TypeError:                              # older: (model, dst, qM)
            mujoco.mj_fullM(model, full, data.qM)
        np.testing.assert_allclose(full, p2.mass_matrix(q), atol=1e-12)


def test_planar_dynamics_consistent():
    rng = np.random.default_rng(3)
    q, qd, qdd = rng.normal(size=(3, 50, 2))
    tau = p2.inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose(p2.forward_dynamics(q, qd, tau), qdd, atol=1e-10)
    m = p2.mass_matrix(q)
    assert np.allclose(m, np.swapaxes(m, -1, -2)) and np.all(np.linalg.eigvalsh(m) > 0)


def test_planar_ik_fk_and_unreachable():
    for n in ARM_LINES:
        xy = p2.teacher(n).xy
        q = p2.inverse_kinematics(xy)
        np.testing.assert_allclose(p2.forward_kinematics(q), xy, atol=1e-12)
        assert np.all(q[:, 1] >= 0) and np.all(q[:, 1] <= np.pi)
        assert np.max(np.abs(np.diff(q, axis=0))) < 0.05          # continuous
    with pytest.raises(ValueError, match="sample 1"):
        p2.inverse_kinematics([[0.5, 0.5], [1.2, 0.0]])


def test_planar_mujoco_matches_analytic_after_half_second():
    t = np.arange(250) * 2e-3
    tau = np.column_stack([4.0 * np.sin(2 * np.pi * 2 * t), -0.8 * np.cos(2 * np.pi * 3 * t) + 0.3])
    q0 = np.array([0.4, 1.3])
    qa, _ = p2.simulate(q0, np.zeros(2), tau)
    qm, _ = p2.simulate_mujoco(q0, np.zeros(2), tau)
    assert np.ptp(qa[:, 0]) > 0.2                                  # the arm really moved
    assert np.max(np.abs(qa[-1] - qm[-1])) < 1e-4
    tch = p2.teacher(1)
    qa, _ = p2.simulate(tch.q[0], np.zeros(2), tch.tau)
    qm, _ = p2.simulate_mujoco(tch.q[0], np.zeros(2), tch.tau)
    assert np.max(np.abs(qa - qm)) < 1e-4


@pytest.mark.parametrize("mt_ms", p2.MOVEMENT_TIMES_MS)
def test_planar_teacher_torques_reproduce_lines(mt_ms):
    for n in ARM_LINES:
        tch = p2.teacher(n, mt_ms)
        assert tch.q.shape == tch.tau.shape == (int(mt_ms / 2), 2)
        for engine in ("analytic", "mujoco"):
            assert nce(tch.xy, p2.replay_teacher(tch, engine)) < 0.01, (n, engine)


def test_planar_torque_ranges_match_facts():
    ours = p2.torque_ranges((500.0,))
    for k, (lo, hi) in p2.AUTHOR_TORQUE_RANGE.items():
        assert abs(ours[k][0] - lo) < 0.01 and abs(ours[k][1] - hi) < 0.01, (k, ours[k])


# ------------------------------------------------------------------------------ Baxter kinematics


def test_pen_tip_numpy_matches_mujoco():
    rng = np.random.default_rng(5)
    q7 = rng.uniform(baxter.LOWER, baxter.UPPER, size=(60, 7))
    np.testing.assert_allclose(baxter.pen_tip(q7), baxter.pen_tip_mujoco(q7), rtol=0, atol=1e-9)
    q4 = q7[:20, list(baxter.ACTIVE)].reshape(4, 5, 4)
    tip = baxter.pen_tip(q4)
    assert tip.shape == (4, 5, 3)
    np.testing.assert_allclose(tip, baxter.pen_tip_mujoco(q4), rtol=0, atol=1e-9)


def _chain_numpy(q7, frames=False):
    """The forward kinematics as numpy's stacked matmuls give it (one BLAS call per pose and product)."""
    shape = q7.shape[:-1]
    p = np.broadcast_to(baxter._P_MOUNT, shape + (3,))
    r = np.broadcast_to(baxter._R_MOUNT, shape + (3, 3))
    rz = baxter._rz(q7)
    axes, origins = [], []
    for i in range(7):
        p = p + r @ baxter._POS[i]
        r = r @ baxter._ROT[i]
        axes.append(r[..., :, 2])
        origins.append(p)
        r = r @ rz[..., i, :, :]
    z = r[..., :, 2]
    return p + (baxter.FLANGE + baxter.PEN_LENGTH) * z, z, np.stack(axes, -2), np.stack(origins, -2)


def test_pen_chain_bit_for_bit_numpys_matmuls():
    """The kernel's per-pose z-rotation product and the one-call link transforms give numpy's stacked
    matmuls' values exactly (the FMA chain OpenBLAS forms a 3 x 3 product with), for single poses,
    trajectories, stacks of them and zero joints; and a wrong shape is refused."""
    import platform

    from lsmarm import _kernel

    if platform.machine() not in ("x86_64", "AMD64"):
        pytest.skip("the reference is numpy's OpenBLAS product, whose rounding is that of x86-64's FMA kernels")
    rng = np.random.default_rng(3)
    for shape in [(4,), (7,), (1, 4), (2, 4), (500, 4), (3, 40, 7)]:
        for scale in (0.1, 1.0, 10.0):
            q = rng.normal(0, scale, shape)
            q[..., 0] = np.where(rng.random(shape[:-1]) < 0.3, 0.0, q[..., 0])
            q7 = baxter.as_sdk_joints(q)
            for got, want in zip(baxter._chain(q7, frames=True), _chain_numpy(q7)):
                assert got.shape == want.shape and np.array_equal(got, want)
    with pytest.raises(ValueError, match="shaped"):
        _kernel.rz_product(np.zeros((2, 3, 3)), np.zeros(3), np.zeros(2))


def test_world_frame_matches_thesis():
    tip = baxter.pen_tip(baxter.SQUARE_START)
    assert np.max(np.abs(tip - [-0.3408, 0.2965, 0.7398])) < 1e-3
    model = baxter.load_scene()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    s0 = data.body("left_upper_shoulder").xpos        # the S0 joint origin
    assert np.max(np.abs(s0 - [-0.2591, -0.1362, 1.054])) < 1e-3
    table = data.geom("table_top")
    assert abs(table.xpos[2] + model.geom("table_top").size[2] - baxter.TABLE_Z) < 1e-9
    keys = {model.key(i).name: model.key(i).qpos for i in range(model.nkey)}
    np.testing.assert_allclose(keys["untuck"], baxter.UNTUCK)
    np.testing.assert_allclose(keys["square_start"], baxter.as_sdk_joints(baxter.SQUARE_START))
    np.testing.assert_allclose(keys["circle_start"], baxter.as_sdk_joints(baxter.CIRCLE_START))


def test_pen_vertical_identity():
    rng = np.random.default_rng(2)
    s0, s1, e1 = rng.uniform(-0.8, 0.8, 10), rng.uniform(-0.8, 0.2, 10), rng.uniform(0.5, 2.0, 10)
    q = np.column_stack([s0, s1, e1, np.pi / 2 - s1 - e1])
    assert np.max(baxter.pen_tilt_deg(q)) < 1e-6


def test_arm_holds_untuck_with_gravity_compensation():
    model = baxter.load_scene()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("untuck").id)
    mujoco.mj_step(model, data, nstep=1000)
    assert np.max(np.abs(data.qpos[:7] - baxter.UNTUCK)) < 1e-3


# ------------------------------------------------------------------------------ Baxter IK


@pytest.mark.parametrize("name", SHAPES)
def test_shape_ik_checks(name):
    joints = baxter.shape_joints(name)
    path = shape_path(name, relative=True)
    assert joints.shape == (len(path), 4)
    rep = baxter.ik_report(joints, path, baxter.START_JOINTS[name])
    assert rep["max_target_error_m"] < 1e-3
    assert rep["max_tilt_deg"] < 0.5
    assert rep["max_table_error_m"] < 0.5e-3
    assert np.max(np.abs(np.diff(joints, axis=0))) < 0.05        # continuous
    np.testing.assert_array_less(baxter.LOWER[list(baxter.ACTIVE)], joints.min(0))


def test_line_ik_and_start_orientation_ranges():
    for n in ARM_LINES:
        j = baxter.line_joints(n)
        rep = baxter.ik_report(j, baxter_line(n), baxter.SQUARE_START)
        assert rep["max_target_error_m"] < 1e-3 and rep["max_tilt_deg"] < 0.5
    # holding the start pose's tilt (as V-REP did) gives the author's joint ranges over the square
    rep = baxter.ik_report(baxter.shape_joints("square", "start"), shape_path("square", relative=True),
                           baxter.SQUARE_START)
    for k, (lo, hi) in baxter.AUTHOR_SQUARE_RANGES.items():
        assert abs(rep["ranges"][k][0] - lo) < 0.015 and abs(rep["ranges"][k][1] - hi) < 0.015, k


def test_ik_unreachable_names_sample():
    path = np.zeros((5, 2))
    path[3] = [1.5, 0.0]
    with pytest.raises(ValueError, match="sample 3"):
        baxter.path_to_joints(path, baxter.SQUARE_START)


def test_compare_with_vrep(author_data):
    for name in SHAPES:
        c = baxter.compare_with_vrep(name, author_data, orientation="start")
        assert c["max_abs_rad"].shape == c["rms_rad"].shape == (4,)
        assert np.all(c["max_abs_rad"] < 0.02) and np.all(c["rms_rad"] < 0.01), c
        v = baxter.compare_with_vrep(name, author_data, orientation="vertical")
        # V-REP's pen leaned about 2 degrees: W1 then differs by ~0.04-0.08 rad from a vertical pen
        assert 1.5 < v["vrep_tilt_deg"][0] < v["vrep_tilt_deg"][1] < 3.0
        assert v["max_abs_rad"][3] > c["max_abs_rad"][3]


def test_author_data_dir_missing(tmp_path, monkeypatch):
    monkeypatch.delenv("LSMARM_AUTHOR_DATA", raising=False)
    with pytest.raises(FileNotFoundError):
        baxter.author_data_dir()
    with pytest.raises(FileNotFoundError):
        baxter.author_data_dir(tmp_path / "nope")


# ------------------------------------------------------------------------------ replay and export


def test_replay_tracks_square():
    joints = baxter.shape_joints("square")
    r = baxter.replay(joints)
    assert r.tip.shape == (len(joints), 3)
    assert r.max_tip_error < 5e-3 and r.rms_tip_error < 2e-3
    assert np.max(np.abs(r.tip[:, 2] - baxter.TABLE_Z)) < 1e-3
    lagged = baxter.replay(joints, velocity_feedforward=False)
    assert lagged.rms_tip_error > r.rms_tip_error


def test_playback_csv_roundtrip(tmp_path):
    joints = baxter.shape_joints("triangle")[:50]
    f = baxter.write_playback_csv(tmp_path / "tri.csv", joints)
    header = f.read_text().splitlines()[0]
    assert header == ("time,left_s0,left_s1,left_e0,left_e1,left_w0,left_w1,left_w2,left_gripper,"
                      "right_s0,right_s1,right_e0,right_e1,right_w0,right_w1,right_w2,right_gripper")
    t, cols = baxter.read_playback_csv(f)
    np.testing.assert_allclose(t, np.arange(50) * 2e-3)
    for i, j in enumerate(baxter.ACTIVE_NAMES):
        np.testing.assert_array_equal(cols[f"left_{j}"], joints[:, i])
    assert np.all(cols["left_e0"] == 0) and np.all(cols["left_w2"] == 0)
    np.testing.assert_array_equal(cols["right_e1"], baxter.RIGHT_UNTUCK[3])
    bad = joints.copy()
    bad[7, 2] = 3.0                                   # E1 beyond 2.618 rad
    with pytest.raises(ValueError, match="sample 7"):
        baxter.write_playback_csv(tmp_path / "bad.csv", bad)


# ------------------------------------------------------------------------------ rendering


def test_render_or_clear_error():
    from lsmarm.robots import render
    if not render.available():
        with pytest.raises(render.RenderingUnavailable, match="apt-get install"):
            render.backend()
        return
    joints = baxter.shape_joints("square")
    tip = baxter.pen_tip(joints)
    cam = dict(lookat=tip.mean(0), distance=0.5, azimuth=-90.0, elevation=-89.0)
    plain = render.render_baxter(joints[0], width=160, height=120, **cam)
    inked = render.render_baxter(joints[0], ink=tip, width=160, height=120, **cam)
    assert plain.shape == (120, 160, 3) and plain.dtype == np.uint8 and plain.std() > 5
    assert np.mean(np.any(plain != inked, axis=2)) > 0.005      # the trace shows on the table


def test_render_without_gl_raises_clear_error(monkeypatch):
    from lsmarm.robots import render
    monkeypatch.setattr(render, "_probe", lambda b: f"no {b} library")
    render.backend.cache_clear()
    try:
        assert not render.available()
        with pytest.raises(render.RenderingUnavailable, match="libosmesa6"):
            render.render_baxter(baxter.UNTUCK, width=32, height=32)
    finally:
        render.backend.cache_clear()
