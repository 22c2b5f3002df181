"""Robot figures: ``python -m lsmarm.robots.figures --out figures/robots`` (PNG + PDF).

- baxter_untuck, baxter_square_start: rendered scene (when offscreen GL works) beside the arm's
  kinematic chain seen from above and from the side (m);
- baxter_ink_{shape}: the replayed tip path drawn on the table (rendered) beside target vs replayed path;
- planar_workspace: the chapter-3 arm's reachable hand positions over the joint ranges, with the lines;
- planar_teacher_{500,1000,2000}ms: joints and torques of the four lines;
- baxter_teacher_{square,triangle,circle,line1..4}: joint teacher trajectories (with the author's
  V-REP ones when LSMARM_AUTHOR_DATA or --author-data names the data) and the tip path on the table.
Also writes robots_report.json with the measured checks (IK errors, V-REP comparison, torque ranges,
replay tracking errors).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..plotting import save_figure  # noqa: E402
from ..tasks import ARM_LINES, SHAPES, baxter_line, shape_path  # noqa: E402
from . import baxter, planar2dof as p2, render  # noqa: E402

JOINT_LABELS = ("S0", "S1", "E1", "W1")


def _chain_points(joints) -> np.ndarray:
    """World positions (9, 3) m: arm mount, the 7 joint origins and the pen tip."""
    q7 = baxter.as_sdk_joints(np.asarray(joints, dtype=np.float64))
    tip, _, _, origins = baxter._chain(q7, frames=True)
    return np.vstack([baxter._P_MOUNT, origins, tip])


def _draw_chain(ax_top, ax_side, joints, color="C3", label=None):
    pts = _chain_points(joints)
    ax_top.plot(pts[:, 0], pts[:, 1], "-o", color=color, ms=3, label=label)
    ax_side.plot(pts[:, 1], pts[:, 2], "-o", color=color, ms=3, label=label)


def _table_lines(ax_top, ax_side):
    ax_side.axhline(baxter.TABLE_Z, color="0.5", lw=1, ls="--", label=f"table top z = {baxter.TABLE_Z} m")
    ax_top.add_patch(plt.Rectangle((-0.75, 0.0), 0.9, 0.7, fc="0.93", ec="0.6", zorder=0))


def _try_render(**kw):
    try:
        return render.render_baxter(**kw), None
    except render.RenderingUnavailable as err:
        return None, str(err)


def fig_pose(out: Path, name: str, joints, title: str) -> list[Path]:
    img, err = _try_render(joints=joints, width=640, height=480)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), gridspec_kw={"width_ratios": [1.4, 1, 1]})
    if img is not None:
        axes[0].imshow(img)
        axes[0].set_title(f"{title} (MuJoCo render)")
    else:
        axes[0].text(0.5, 0.5, "rendering unavailable:\n" + err[:200], ha="center", va="center", wrap=True,
                     fontsize=8)
    axes[0].axis("off")
    _table_lines(axes[1], axes[2])
    _draw_chain(axes[1], axes[2], joints, label="left arm")
    tip = baxter.pen_tip(joints)
    axes[1].plot(*tip[:2], "k*", ms=10, label=f"pen tip ({tip[0]:.4f}, {tip[1]:.4f}, {tip[2]:.4f}) m")
    axes[1].set(xlabel="world x (m)", ylabel="world y (m)", title="from above", aspect="equal")
    axes[2].set(xlabel="world y (m)", ylabel="world z (m)", title="from the side (robot's left)",
                aspect="equal")
    axes[1].legend(fontsize=7, loc="lower left")
    axes[2].legend(fontsize=7, loc="lower left")
    return save_figure(fig, out, name)


def fig_ink(out: Path, name: str) -> tuple[list[Path], dict]:
    joints = baxter.shape_joints(name)
    rep = baxter.replay(joints)
    targets = baxter.tip_targets(shape_path(name, relative=True), baxter.START_JOINTS[name])
    centre = targets.mean(axis=0)
    img, err = _try_render(joints=joints[-1], ink=rep.tip, width=640, height=480, lookat=centre,
                           distance=0.75, azimuth=-60.0, elevation=-55.0)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), gridspec_kw={"width_ratios": [1.4, 1]})
    if img is not None:
        axes[0].imshow(img)
        axes[0].set_title(f"{name}: ink trace of the replayed pen on the table")
    else:
        axes[0].text(0.5, 0.5, "rendering unavailable:\n" + err[:200], ha="center", va="center", fontsize=8)
    axes[0].axis("off")
    ax = axes[1]
    ax.plot(1e3 * (targets[:, 0] - centre[0]), 1e3 * (targets[:, 1] - centre[1]), "k--", lw=1, label="target")
    ax.plot(1e3 * (rep.tip[:, 0] - centre[0]), 1e3 * (rep.tip[:, 1] - centre[1]), "C0", lw=1.2,
            label=f"replayed tip (max err {1e3 * rep.max_tip_error:.2f} mm)")
    ax.set(xlabel="x - figure centre (mm)", ylabel="y - figure centre (mm)", aspect="equal",
           title="position-mode replay in MuJoCo")
    ax.legend(fontsize=8)
    info = {"max_tip_error_m": rep.max_tip_error, "rms_tip_error_m": rep.rms_tip_error,
            "max_table_deviation_m": float(np.max(np.abs(rep.tip[:, 2] - baxter.TABLE_Z)))}
    return save_figure(fig, out, f"baxter_ink_{name}"), info


def fig_workspace(out: Path) -> list[Path]:
    ws = p2.workspace(121)
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.scatter(ws[:, 0], ws[:, 1], s=1, c="0.75", label=r"reachable, $\theta_1 \in [-\pi/6, \pi]$, "
               r"$\theta_2 \in [0, \pi]$")
    for n in ARM_LINES:
        t = p2.teacher(n)
        ax.plot(t.xy[:, 0], t.xy[:, 1], lw=2, color=f"C{n - 1}", label=f"trajectory {n}")
        ax.plot(*t.xy[0], "o", color=f"C{n - 1}")
        e, h = p2.elbow_position(t.q[0]), t.xy[0]
        ax.plot([0, e[0], h[0]], [0, e[1], h[1]], "-", color=f"C{n - 1}", lw=0.8, alpha=0.6)
    ax.plot(0, 0, "ks", label="shoulder")
    ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal", title="Planar 2-DOF arm: workspace and the four lines")
    ax.legend(fontsize=7, loc="lower left")
    return save_figure(fig, out, "planar_workspace")


def fig_planar_teacher(out: Path, mt_ms: float) -> list[Path]:
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for n in ARM_LINES:
        t = p2.teacher(n, mt_ms)
        for k in range(2):
            axes[0, k].plot(t.t_ms, t.q[:, k], color=f"C{n - 1}", label=f"trajectory {n}")
            axes[1, k].plot(t.t_ms, t.tau[:, k], color=f"C{n - 1}")
    for k in range(2):
        axes[0, k].set(ylabel=rf"$\theta_{k + 1}$ (rad)")
        axes[1, k].set(ylabel=rf"$\tau_{k + 1}$ (N m)", xlabel="time (ms)")
        lo, hi = p2.AUTHOR_TORQUE_RANGE[f"tau{k + 1}"]
        if mt_ms == 500.0:
            for v in (lo, hi):
                axes[1, k].axhline(v, color="0.5", ls=":", lw=1)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Planar arm teacher data, movement time {mt_ms:g} ms (dotted: the thesis's torque range)")
    return save_figure(fig, out, f"planar_teacher_{int(mt_ms)}ms")


def fig_baxter_teacher(out: Path, name: str, joints, path_xy, start, vrep=None) -> list[Path]:
    t = np.arange(len(joints)) * 2.0
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), gridspec_kw={"width_ratios": [1.6, 1]})
    for i, lab in enumerate(JOINT_LABELS):
        axes[0].plot(t, joints[:, i], color=f"C{i}", label=f"{lab} (ours)")
        if vrep is not None:
            axes[0].plot(np.arange(len(vrep)) * 2.0, vrep[:, i], color=f"C{i}", ls="--", lw=1,
                         label=f"{lab} (V-REP)")
    axes[0].set(xlabel="time (ms)", ylabel="joint angle (rad)", title=f"{name}: joint teacher trajectory")
    axes[0].legend(fontsize=7, ncol=2)
    tip = baxter.pen_tip(joints)
    tgt = baxter.tip_targets(path_xy, start)
    axes[1].plot(tgt[:, 0], tgt[:, 1], "k--", lw=1, label="target")
    axes[1].plot(tip[:, 0], tip[:, 1], "C0", lw=1, label="pen tip (our IK)")
    if vrep is not None:
        vt = baxter.pen_tip(vrep)
        axes[1].plot(vt[:, 0], vt[:, 1], "C3", lw=1, label="pen tip (V-REP joints)")
    axes[1].set(xlabel="world x (m)", ylabel="world y (m)", aspect="equal", title="tip on the table")
    axes[1].legend(fontsize=7)
    return save_figure(fig, out, f"baxter_teacher_{name}")


def main(argv=None) -> int:
    """Command line entry point; returns the exit status."""
    ap = argparse.ArgumentParser(prog="python -m lsmarm.robots.figures", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="figures/robots", help="output directory (default figures/robots)")
    ap.add_argument("--author-data", default=None, help="author-data directory (default $LSMARM_AUTHOR_DATA)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        data_dir = baxter.author_data_dir(args.author_data)
    except FileNotFoundError:
        data_dir = None
    report: dict = {"render_backend": render.backend() if render.available() else None}
    written = []
    written += fig_pose(out, "baxter_untuck", baxter.UNTUCK, "untuck")
    written += fig_pose(out, "baxter_square_start", baxter.as_sdk_joints(baxter.SQUARE_START), "square start")
    written += fig_workspace(out)
    for mt in p2.MOVEMENT_TIMES_MS:
        written += fig_planar_teacher(out, mt)
    report["planar_torque_ranges_Nm"] = {f"{int(mt)}ms": p2.torque_ranges((mt,)) for mt in p2.MOVEMENT_TIMES_MS}
    report["facts_torque_ranges_Nm"] = p2.AUTHOR_TORQUE_RANGE
    report["baxter_square_start_tip_m"] = baxter.pen_tip(baxter.SQUARE_START).tolist()
    report["ik"], report["vrep"], report["replay"] = {}, {}, {}
    for name in SHAPES:
        joints = baxter.shape_joints(name)
        path = shape_path(name, relative=True)
        vrep = baxter.vrep_joints(name, data_dir) if data_dir is not None else None
        written += fig_baxter_teacher(out, name, joints, path, baxter.START_JOINTS[name], vrep)
        report["ik"][name] = baxter.ik_report(joints, path, baxter.START_JOINTS[name])
        if data_dir is not None:
            report["vrep"][name] = {o: {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                        for k, v in baxter.compare_with_vrep(name, data_dir, o).items()}
                                    for o in baxter.ORIENTATIONS}
        paths, info = fig_ink(out, name)
        written += paths
        report["replay"][name] = info
    for n in ARM_LINES:
        joints = baxter.line_joints(n)
        written += fig_baxter_teacher(out, f"line{n}", joints, baxter_line(n), baxter.SQUARE_START)
        report["ik"][f"line{n}"] = baxter.ik_report(joints, baxter_line(n), baxter.SQUARE_START)
    (out / "robots_report.json").write_text(json.dumps(report, indent=1))
    print(f"wrote {len(written)} figure files and robots_report.json to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
