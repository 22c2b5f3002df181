"""Chapter 4 report: the chapter's statements beside our run, each decided by a computed test (the
reporting standard of :mod:`chapters.reporting`; figures/ch4/report.{md,json}).

Chapter 4 reports no numbers about its results (section 4.3 reads Figures 4.4-4.6): every statement is a
claim row whose test and bound (:data:`chapters.ch4.config.BOUNDS`, fixed before the runs) are in the row.
Each claim is decided on the thesis-sized sample (the first ``test_trials`` trials per line); with a large
run, the row also says in how many of 1000 samples of that size drawn from the large run the test holds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from chapters import reporting as R

from lsmarm.bench import machine_line
from lsmarm.robots.baxter import TABLE_Z

from .config import BOUNDS, THESIS_LINES, THESIS_RESULTS
from .experiment import CH3_DELAY_STEPS, CH3_TRAIN_TRIALS, DT_MS, JOINTS, mean_lag_ms, median0

CLAIM_RESAMPLES = 1000
B = BOUNDS
C = THESIS_RESULTS["claims"]


def _round(d: dict, digits: int = 3) -> dict:
    return {k: (round(float(v), digits) if v is not None else None) for k, v in d.items()}


def joint_margin(exp) -> float:
    """The smallest distance (rad) of any teacher joint of any line from its URDF limit."""
    from lsmarm.robots import baxter

    allj = np.concatenate([s.teacher for s in exp.lines.values()])
    lo, hi = baxter.LOWER[list(baxter.ACTIVE)], baxter.UPPER[list(baxter.ACTIVE)]
    return float(np.min(np.minimum(allj - lo, hi - allj)))


def claim_tests(analysis: dict) -> list[tuple[str, str, str, Callable]]:
    """(quantity, thesis text, definition, test) of every claim of section 4.3; ``test(idx)`` -> (value,
    holds or None) on the trials ``idx`` of every line."""
    L = analysis["lines"]
    out = []
    others = [n for n in L if n != 2]
    if others:
        def follow(idx):
            v = {f"line {n}": float(median0(L[n]["nrmse"][idx]).max()) for n in others}
            return _round(v), all(x <= B["follow_nrmse"] for x in v.values())

        out.append(("joint curves follow the teacher (lines " + ", ".join(map(str, others)) + ")", C["follow"],
                    f"per line, the largest over S0, S1, E1, W1 of the median over trials of the RMS joint error "
                    f"divided by the joint's excursion (the absolute gain) is at most {B['follow_nrmse']:g} on every "
                    "line but line 2 (the thesis's exception)", follow))
    if 2 in L:
        def lag2(idx):
            lags = mean_lag_ms(L[2], idx)
            ok = bool(lags.min() >= B["lag_min_ms"] and np.ptp(lags) <= B["lag_spread_ms"])
            return {j: float(x) for j, x in zip(JOINTS, lags)}, ok

        out.append(("line 2 lags by a constant delay on all joints (lag per joint, ms)", C["lag"],
                    f"each joint's lag is the shift (within +-{B['lag_search_ms']:g} ms) that best aligns a trial's "
                    f"curve with the teacher (least RMS of the normalised difference), median over trials; holds "
                    f"when every joint lags at least {B['lag_min_ms']:g} ms and the four lags lie within "
                    f"{B['lag_spread_ms']:g} ms", lag2))
    if others and 2 in L:
        def only2(idx):
            v = {f"line {n}": float(np.abs(mean_lag_ms(L[n], idx)).max()) for n in others}
            return v, all(x < B["lag_min_ms"] for x in v.values())

        out.append(("only line 2 lags (largest absolute lag over the joints of the other lines, ms)", C["lag"],
                    f"the other lines' joints lag less than {B['lag_min_ms']:g} ms (same lag as above)", only2))

    def recover(idx):
        j = int(sum(L[n]["jerks"][idx].sum() for n in L))
        r = int(sum(L[n]["recovered"][idx].sum() for n in L))
        jd = int(sum(L[n]["drawn_jerks"][idx].sum() for n in L))
        rd = int(sum(L[n]["drawn_recovered"][idx].sum() for n in L))
        far = max(float(L[n]["fk_path_dist"][idx].max()) for n in L)
        return {"commanded pen": f"{r} of {j} recovered", "drawn pen": f"{rd} of {jd} recovered",
                "farthest the commanded pen gets from its line (mm)": round(1000 * far, 2)}, \
            (None if j == 0 else r / j >= B["recover_fraction"])

    out.append(("the robot recovers from jerky moments", C["recover"],
                f"a jerky moment is a 2 ms step (in the middle 80 % of the movement) in which the commanded pen "
                f"(forward kinematics of the liquid's output) moves more than {B['jerk_factor']:g} x the teacher's "
                f"largest step; it recovers when the commanded pen is back within {B['recover_mm']:g} mm of the "
                f"line within {B['recover_ms']:g} ms; holds when at least {100 * B['recover_fraction']:g} % of "
                "the jerky moments of all lines recover (n/a without any); the same count on the drawn pen (the "
                "MuJoCo arm's servos smooth the liquid's steps) is shown beside it", recover))

    def accumulate(idx):
        v = {f"line {n}": float(L[n]["slope"][idx].mean()) for n in L}
        ok = all(x <= B["accumulate_slope"] for x in v.values())
        v.update({f"commanded line {n}": float(L[n]["fk_slope"][idx].mean()) for n in L})
        return _round(v), ok

    out.append(("the error does not accumulate (second-half slope, % of the line's length per 100 ms)",
                C["accumulate"], "the least-squares slope of the mean error curve over the second half of the "
                f"movement (where chapter 3's grows linearly, section 3.3.1.1) is at most {B['accumulate_slope']:g} "
                "on every line (the drawn pen; the commanded pen's slopes are shown beside)", accumulate))
    if 1 in L:
        def line1(idx):
            s, e = float(L[1]["start_err"][idx].mean()), float(L[1]["end_err"][idx].mean())
            ratio = e / s if s > 0 else float("inf")
            fs, fe = float(L[1]["fk_start_err"][idx].mean()), float(L[1]["fk_end_err"][idx].mean())
            return {"start mm": round(1000 * s, 3), "end mm": round(1000 * e, 3),
                    "commanded start mm": round(1000 * fs, 3), "commanded end mm": round(1000 * fe, 3)}, \
                bool(1 / B["line1_ratio"] <= ratio <= B["line1_ratio"])

        out.append(("line 1 ends with about its starting error", C["line1"],
                    f"the mean error over the first {B['end_window_ms']:g} ms of generated samples (from 2 ms; "
                    f"sample 0 is the given start) and over the last {B['end_window_ms']:g} ms agree within a "
                    f"factor {B['line1_ratio']:g} (the drawn pen; the commanded pen's are shown beside)", line1))

    xy = {n: np.ascontiguousarray(L[n]["tip"][:, :, :2]) for n in L}
    sq = {n: np.mean(np.sum(xy[n] ** 2, axis=2), axis=1) for n in L}

    def repeat(idx):
        # the pooled RMS distance from the mean path: mean |x|^2 over trials and samples minus mean |mean x|^2
        v = {}
        for n in L:
            m = xy[n][idx].mean(axis=0)
            v[f"line {n}"] = 1000 * float(np.sqrt(max(sq[n][idx].mean() - np.mean(np.sum(m * m, axis=1)), 0.0)))
        ok = all(v[f"line {n}"] / 1000 <= B["repeat_fraction"] * L[n]["length"] for n in L)
        return _round(v, 2), ok

    out.append(("repeatability over the trials (RMS spread about the mean drawn path, mm)", C["repeat"],
                f"the drawn paths' RMS distance from their mean path at the same time, pooled over the trials, is "
                f"at most {100 * B['repeat_fraction']:g} % of the line's length on every line", repeat))
    return out


def claim_rows(result, analysis: dict) -> list[R.Row]:
    """The claims of section 4.3, decided on the thesis-sized sample (and resampled from the large run)."""
    cfg = result.config
    n = analysis["n"]
    N = min(a["N"] for a in analysis["lines"].values())
    sample = np.arange(n)
    rows = []
    for quantity, thesis, definition, test in claim_tests(analysis):
        value, holds = test(sample)
        note, extra = "", {}
        if N >= 2 * n:
            rate = R.predictive(np.arange(N, dtype=np.float64), n, lambda v: float(bool(test(v.astype(int))[1])),
                                n_resamples=CLAIM_RESAMPLES, seed=cfg.seed).mean()
            note = f"holds in {100 * rate:.0f} % of {CLAIM_RESAMPLES} {n}-trial samples of our {N}-trial run"
            extra["large_run_rate"] = float(rate)
        rows.append(R.claim_row(quantity, thesis, value, holds, definition, note=note, **extra))
    return rows


def chapter3_rows(result, analysis: dict) -> list[R.Row]:
    """Section 4.3's comparison with chapter 3: our chapter-3 Set B against the thesis's description of
    it (section 3.3.1.1) and against chapter 4."""
    ch3, L = analysis["ch3"], analysis["lines"]
    if not ch3:
        return []
    n = analysis["n"]
    rows = []
    half = {k: 1000 * float(a["err"][:n, : int(250 / DT_MS)].mean(axis=0).max()) for k, a in ch3.items()}
    rows.append(R.claim_row(
        "chapter 3 Set B (ours): largest mean error before 250 ms (mm)", "before that point [250 ms], the maximum "
        "error is below 2cm for all trajectories (3.3.1.1)", _round({f"line {k}": v for k, v in half.items()}, 1),
        all(v < 20.0 for v in half.values()), "the maximum over the first 250 ms of the mean error curve (distance "
        "from the planned hand position at the same time) is below 20 mm on every line",
        note=f"{n} trials per line (the thesis: 50)"))
    sl = {k: float(a["slope"][:n].mean()) for k, a in ch3.items()}
    rows.append(R.claim_row(
        "chapter 3 Set B (ours): the error accumulates (second-half slope, % of the line's length per 100 ms)",
        "the curves have a distinct linear growth while the velocity decreases after half the trajectory "
        "(3.3.1.1)", _round({f"line {k}": v for k, v in sl.items()}),
        all(v > B["accumulate_slope"] for v in sl.values()),
        f"the slope of the mean error curve over the second half of the movement is above {B['accumulate_slope']:g} "
        "on every line"))
    a = np.concatenate([L[k]["slope"][:n] for k in L])
    b = np.concatenate([ch3[k]["slope"][:n] for k in ch3])
    rows.append(R.comparison_row(
        "second-half error slope, chapter 4 (a) against our chapter-3 Set B (b), % of the line's length per 100 ms",
        a, b, "a < b", C["chapter3"], unit="%/100 ms", seed=result.config.seed))
    return rows


def setup_rows(result, analysis: dict) -> list[R.Row]:
    """What the run is: the lines against section 4.2.1's list, their reachability, the distinct start
    patterns, and the counts against section 4.2's."""
    from lsmarm.robots import baxter

    cfg = result.config
    exp = result.experiment
    rows = []
    origin = np.array([cfg.origin_x, cfg.origin_y])
    ours = {n: (tuple(float(v) for v in np.round(s.xy[0] - origin, 2)),
                tuple(float(v) for v in np.round(s.xy[-1] - origin, 2))) for n, s in exp.lines.items()}
    same = all(np.allclose(ours[n], THESIS_LINES[n], atol=1e-9) for n in ours)
    rows.append(R.claim_row("the lines are chapter 3's divided by 3 (start, end relative to the origin, m)",
                            "; ".join(f"{n}: {THESIS_LINES[n][0]} -> {THESIS_LINES[n][1]}" for n in ours) + " (4.2.1)",
                            {f"line {n}": f"{v[0]} -> {v[1]}" for n, v in ours.items()}, same,
                            "our planned lines' start and end minus the origin, rounded to 2 decimals, equal section "
                            "4.2.1's list (the minimum-jerk line stops one 2 ms sample before its end point)"))
    worst = {"target_m": 0.0, "tilt_deg": 0.0}
    for s in exp.lines.values():
        tip, z = baxter.pen_pose(s.teacher)
        worst["target_m"] = max(worst["target_m"], float(np.abs(tip - np.column_stack(
            [s.xy, np.full(len(s.xy), baxter.TABLE_Z)])).max()))
        worst["tilt_deg"] = max(worst["tilt_deg"], float(np.degrees(np.arccos(np.clip(-z[:, 2], -1, 1))).max()))
    margin = joint_margin(exp)
    rows.append(R.claim_row("every line is reachable with the pen vertical", "the pen is kept at 90 degrees from the "
                            "table and the height is held the same (4.2.6)",
                            {"max tip error (m)": worst["target_m"], "max tilt (deg)": round(worst["tilt_deg"], 6),
                             "closest joint limit (rad)": round(margin, 3)},
                            worst["target_m"] < 1e-6 and worst["tilt_deg"] < 0.01 and margin > 0,
                            "our IK's teacher puts the pen tip within 1 um of every planned point on the table, the "
                            "pen within 0.01 degrees of vertical and every joint inside its URDF limits"))
    starts = {n: tuple(int(i) % exp.code.group_size for i in exp.code.indices(s.teacher[0])[0])
              for n, s in exp.lines.items()}
    rows.append(R.claim_row("the lines start from different input patterns (input neuron per joint)",
                            "the LSM only receives the first joint angle values (4.1)",
                            {f"line {n}": str(v) for n, v in starts.items()}, len(set(starts.values())) == len(starts),
                            "the start joints of the lines activate different sets of input neurons on the raw-joint "
                            "grid (with a per-line normalisation every start would be the same pattern)"))
    for r in rows:
        r.kind = "check"  # the set-up's checks: not conclusions of the thesis (seeds.md lists conclusions only)
    T = THESIS_RESULTS
    for q, thesis, ours_v, unit in (
            ("training trials per line", T["train_trials_per_line"], cfg.train_trials, ""),
            ("test trials per line", T["test_trials_per_line"], cfg.test_trials, ""),
            ("input neurons", T["input_neurons"], exp.code.n_inputs, ""),
            ("input gain", T["input_gain_nA"], cfg.amplitude, "nA"),
            ("i_noise and i_offset scale", T["current_scale"], cfg.current_scale, "")):
        rows.append(R.Row(q, thesis, ours_v, "equal" if float(thesis) == float(ours_v) else "differs", unit=unit,
                          kind="setup"))
    return rows


def detail_rows(result, analysis: dict) -> list[R.Row]:
    """Per line: the mean error and the largest normalised joint error (no thesis numbers: the interval is
    the large run's 95 % prediction interval of the n-trial statistic)."""
    cfg = result.config
    n = analysis["n"]
    rows = []
    for k, a in analysis["lines"].items():
        large = a["N"] >= 2 * n
        e = 1000 * a["tip_err"].mean(axis=1)
        rows.append(R.statistic_row(f"line {k}: mean error over the movement", None, e[:n], e if large else None,
                                    unit="mm", seed=cfg.seed,
                                    note="drawn pen against the teacher's pen at the same time"))
        m = a["nrmse"].max(axis=1)
        rows.append(R.statistic_row(f"line {k}: largest normalised RMS joint error", None, m[:n], m if large else None,
                                    seed=cfg.seed, note="RMS error over the joint's excursion, largest of the four"))
    return rows


def rows(result, analysis: dict) -> list[R.Row]:
    """Every row of the report: the set-up, the claims, the comparison with chapter 3, per-line details."""
    return setup_rows(result, analysis) + claim_rows(result, analysis) + chapter3_rows(result, analysis) + \
        detail_rows(result, analysis)


def choices(result) -> dict:
    """Every choice the thesis leaves open, with its reason (the report's header; README.md says the same)."""
    cfg = result.config
    exp = result.experiment
    grids = "; ".join(f"{j} {g[0]:.4f} .. {g[-1]:.4f}" for j, g in zip(JOINTS, exp.code.grids))
    p = exp.spec.params
    out = {
        "lines' placement": f"origin (the chapter-3 shoulder) at table ({cfg.origin_x:g}, {cfg.origin_y:g}) m in the "
        "world frame (the robot faces +y), each line at origin + its chapter-3 coordinates / 3, pen tip on the "
        f"table (z = {TABLE_Z:g} m). The controller gets no target, only its start joints, so the lines must start "
        "from different poses: absolute places, not one shared start. This origin keeps all four lines reachable "
        f"with the pen vertical and every joint at least {joint_margin(exp):.2f} rad from its URDF limits (one of the "
        "origins of a 5 cm grid that keep every joint 0.7 rad or more from its limits); chapter 5's start pose lies "
        "among the lines",
        "movement time": f"{cfg.movement_ms:g} ms per line (not stated in chapter 4; chapter 3's baseline, "
        "sections 3.2.1 and 3.2.5)",
        "teacher": "our damped-least-squares IK of Baxter's left arm over S0, S1, E1, W1 (E0 = W0 = W2 = 0), pen "
        "exactly vertical, continuous from each line's start pose (itself solved from chapter 5's start pose); the "
        "thesis used V-REP's IK dummy",
        "input code": f"{len(JOINTS)} x {cfg.per_joint} = {exp.code.n_inputs} input neurons (section 4.2.2: 300) on "
        f"grids in raw joint space spanning the four lines (rad: {grids}); nearest grid point per joint and step; "
        f"chapter 3's projection (each group onto the excitatory neurons of its own 150-neuron slice, Gaussian "
        f"receptive field SD 3, input i centred at i x 149/{cfg.per_joint}), {cfg.amplitude:g} nA",
        "liquid": f"chapter 3's (structure seed {cfg.liquid_seed}, exact integration, reset drawn at every spike), "
        f"no STP, i_noise {p.i_noise:g} nA and i_offset {p.i_offset[0]:g}-{p.i_offset[1]:g} nA (chapter 3's x "
        f"{cfg.current_scale:g}, section 4.2.2)",
        "readout": f"one readout for the four joints: chapter 3's noisy OLS (section 4.2.3 'the same set up'): "
        f"ordinary least squares with intercept on X + N(0, {cfg.x_noise:g}) and y + N(0, {cfg.y_noise:g}), fresh "
        "noise per training trial; X = the state after each step, y = the next teacher sample",
        "bias and gain": "per line and joint: bias = the curve's start, gain = its value farthest from the start "
        "minus the start (signed), so every normalised curve starts at 0 and reaches 1 (section 4.2.2); the "
        "readout's output is de-normalised by the line's bias and gain",
        "training": f"{cfg.train_trials} teacher-forced trials per line, the lines interleaved; input noise "
        + ("randint(-1, 2) added to every group index (chapter 3, section 3.2.3; section 4.2.2: all four inputs)"
           if cfg.input_noise else "none"),
        "tests": f"{cfg.test_trials} closed-loop trials per line" + (
            f" (the first {cfg.test_trials} of a large run of {cfg.large_trials})" if cfg.large_trials else "") +
        ", no input noise, i_noise kept; the loop starts from the line's "
        "first teacher sample and then feeds back its own output (a joint-position plant); "
        f"{analysis_steps(exp)} steps",
        "drawn lines": "each trial's commanded joints replayed by the MuJoCo arm in position mode (the thesis: V-REP); "
        "the error is the distance from the drawn pen to the teacher's pen at the same time (chapter 3's error "
        "distance, section 3.3.1.1)",
        "chapter 3 reference": (f"our chapter-3 Set B (Table 3.1: STP, i_noise and i_offset / 10, "
                                f"{CH3_DELAY_STEPS * DT_MS:g} ms proprioceptive delay, noise only at the torques), "
                                f"{CH3_TRAIN_TRIALS} training trials per line (section 3.2.5), {cfg.test_trials} tests "
                                "per line (the thesis: 50), the torque-driven planar arm; one noisy-OLS readout for "
                                "both torques (the thesis: one per joint)") if cfg.chapter3 else "not run",
        "claim bounds": ", ".join(f"{k} {v:g}" for k, v in BOUNDS.items()) + " (chapters/ch4/config.py, BOUNDS)",
    }
    return out


def analysis_steps(exp) -> int:
    return int(next(iter(exp.lines.values())).teacher.shape[0] - 1)


def training_section(result) -> str:
    lines = ["| readout | rows | R^2 per output | RMSE per output (normalised) |", "|---|---|---|---|"]
    for c, r in result.readouts.items():
        if r.fit:
            r2 = " / ".join(f"{v:.4f}" for v in np.ravel(r.fit["r2"]))
            rmse = " / ".join(f"{v:.4f}" for v in np.ravel(r.fit["rmse"]))
            lines.append(f"| {c.name} | {int(r.fit['n_rows'])} | {r2} | {rmse} |")
    return "\n".join(lines)


def lines_section(result, analysis: dict) -> str:
    exp = result.experiment
    out = ["| line | start (world m) | end (world m) | length (m) | start joints S0, S1, E1, W1 (rad) | gain (rad) | "
           "lag per joint, median (ms) | mean error (mm) |", "|---|---|---|---|---|---|---|---|"]
    n = analysis["n"]
    for k, s in exp.lines.items():
        a = analysis["lines"][k]
        out.append(f"| {k} | ({s.xy[0, 0]:.4f}, {s.xy[0, 1]:.4f}) | ({s.xy[-1, 0]:.4f}, {s.xy[-1, 1]:.4f}) | "
                   f"{s.length:.4f} | {', '.join(f'{v:.4f}' for v in s.teacher[0])} | "
                   f"{', '.join(f'{v:+.4f}' for v in s.gain)} | "
                   f"{', '.join(f'{v:g}' for v in mean_lag_ms(a, np.arange(n)))} | "
                   f"{1000 * a['tip_err'][:n].mean():.2f} |")
    return "\n".join(out)


def replay_section(analysis: dict) -> str:
    n = analysis["n"]
    out = ["The lines are drawn by the MuJoCo arm replaying the commanded joints (position servos with velocity "
           "feed-forward). Drawn against commanded pen (forward kinematics of the commands):", "",
           "| line | mean error, drawn (mm) | mean error, commanded (mm) | drawn - commanded, max / RMS (mm) |",
           "|---|---|---|---|"]
    for k, a in analysis["lines"].items():
        d = 1000 * a["replay_dev"][:n]
        out.append(f"| {k} | {1000 * a['tip_err'][:n].mean():.2f} | {1000 * a['fk_err'][:n].mean():.2f} | "
                   f"{d.max():.2f} / {np.sqrt(np.mean(d ** 2)):.2f} |")
    return "\n".join(out)


def write(result, analysis: dict, folder: str | Path, extra_sections=(), report_rows=None) -> tuple[Path, Path]:
    """Write report.md and report.json for one run."""
    cfg = result.config
    store = result.store
    header = {
        "backend": cfg.backend, "lines": list(cfg.lines),
        "thesis-sized sample (n) / large run (N) per line": f"{analysis['n']} / "
        f"{min(a['N'] for a in analysis['lines'].values())}",
        "root seed": cfg.seed,
        "wall time of the run (training and tests; a resumed run counts only what it computed), s":
            round(result.seconds, 1),
        "machine": machine_line(),
        "results": str(store.folder), "git revision": store.manifest.get("git_revision"),
    }
    header.update({f"choice: {k}": v for k, v in choices(result).items()})
    sections = [("The lines", lines_section(result, analysis)), ("Training fit", training_section(result)),
                ("Drawn and commanded lines", replay_section(analysis)),
                ("How the numbers were computed",
                 "Joint errors: the commanded joints against the teacher at the same sample; normalised by the "
                 "joint's excursion (the absolute gain). Lags: per trial and joint, the shift that minimises the RMS "
                 "of the normalised difference; the median over trials. Error over time: the distance in the "
                 "table's plane from the drawn pen (MuJoCo replay) to the teacher's pen at the same sample (Figure "
                 "4.6: mean and "
                 "standard error of the n trials). Second-half slope: least squares over samples T/2 .. T-1 in % of "
                 "the line's length per 100 ms (chapter 3's error: the hand's distance from its planned position). "
                 "Claims are decided on the first n trials of each line; the large run's first n trials are that "
                 "sample (a trial's seed does not depend on how many trials run).")]
    sections += list(extra_sections)
    return R.write_report(folder, "Chapter 4: Baxter draws lines with a liquid as a central pattern generator",
                          header, report_rows if report_rows is not None else rows(result, analysis), sections)
