"""Backend equivalence: the cases of issue 4, shared by ``tests/equivalence`` and ``make equivalence``.

Four parts, each runnable on any backend of :mod:`lsmarm.backends` (``native``, ``brian2``, ...):

1. :func:`single_neuron_case` -- one neuron (or a pre -> post pair with one synapse), both step
   semantics, a constant / step / noisy current supplied as the noise array (nA): v traces to
   1e-9 V (1e-6 mV) and identical spike steps.
2. :func:`liquid_case` -- full 600-neuron liquids with the same noise array and input sequence:
   ``bee`` (chapter-5 square liquid 0, the square's teacher with training index noise, 1000 steps)
   and ``exact`` with STP and delays (the chapter-3 liquid with Brian2's rounded delays, so EE
   synapses take 1 step, line 1 of chapter 3 as input, 250 steps): identical rasters.
3. :func:`closed_loop_case` -- a closed-loop square trial of 1000 steps with a readout trained on
   teacher-forced trials (:func:`trained_square_readout`) and shared noise: identical commands.
4. :func:`independent_statistics` -- 20 trials per backend with independent noise (each backend's
   own generator, disjoint seeds): per-trial mean firing rate (Hz), ISI CV and the square's DTW
   cost (m); :func:`ks_compare` gives the two-sample KS p-value with effect sizes.

Floating point: every backend computes in float64; the remaining differences are operation order
(Brian2 works in SI units and simplifies expressions symbolically, the kernel in ms / mV / nA, and
synaptic sums may be added in another order). The suite does not hide them behind a tolerance on
spikes: spike steps must be identical; v is compared at 1e-9 V; commands are compared at 1e-9 rad.
Brian2 delivers spikes in ascending presynaptic index, then creation order, and this backend
creates synapses stably sorted by presynaptic index, the kernel's CSR order.

``python -m lsmarm.equivalence --out figures/equivalence`` writes ``report.md``, a raster overlay
and rate histograms (PNG + PDF).
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from . import backends
from .backends.protocol import ClosedLoopTask, TrialResult, TrialSetup
from .encoding import PopulationCode, arm2dof_code, baxter_code, baxter_index_noise, normalisation, normalise
from .liquid import LiquidSpec, TrialConstants, bee_liquid, brian_era_liquid, trial_constants
from .params import BEE_PARAMS, BRIAN_ERA_PARAMS
from .plotting import save_figure
from .readout import RidgeAccumulator, baxter_training_rows

SQUARE_LIQUID0 = [8504, 6373, 6528, 9820, 4728]
CURRENTS = ("constant", "step", "noisy")
SEMANTICS = ("bee", "exact")
V_TOL_MV = 1e-6          # 1e-9 V
COMMAND_TOL_RAD = 1e-9
KS_ALPHA = 0.01

BACKEND_OPTIONS = {"native": {"threads": 1}, "brian2": {}}


def backend_class(name: str):
    """The backend class called ``name`` (``ValueError`` if unknown or unavailable)."""
    return backends.get(name)


def available_backends(names: Sequence[str] = ("native", "brian2")) -> list[str]:
    """The names among ``names`` whose backend imports here."""
    out = []
    for n in names:
        try:
            backends.get(n)
            out.append(n)
        except ValueError:
            pass
    return out


def make_backend(name: str, spec: LiquidSpec, code: PopulationCode | None, **options):
    """An instance of backend ``name`` with this module's default options (overridable)."""
    opts = dict(BACKEND_OPTIONS.get(name, {}))
    opts.update(options)
    return backend_class(name)(spec, code, **opts)


# --------------------------------------------------------------------------------------------------
# part 1: single neuron


@dataclass
class Case:
    """An open-loop case: spec, code (or None), the trial set-up and (T, G) active inputs."""

    name: str
    spec: LiquidSpec
    code: PopulationCode | None
    setup: TrialSetup
    active: np.ndarray


def single_neuron_spec(semantics: str, synapse: bool) -> LiquidSpec:
    """One excitatory neuron, or a pre -> post pair with one excitatory synapse (w = 70 nA; for
    ``exact`` with Tsodyks-Markram STP and a 2 ms delay rounded to 1 step)."""
    if semantics not in SEMANTICS:
        raise ValueError(f"semantics={semantics!r} is not allowed; choose one of {SEMANTICS}")
    n = 2 if synapse else 1
    s = 1 if synapse else 0
    exact = semantics == "exact"
    return LiquidSpec(
        positions=np.zeros((n, 3)), inhibitory=np.zeros(n, dtype=bool),
        pre=np.zeros(s, dtype=np.int64), post=np.ones(s, dtype=np.int64), weight=np.full(s, 70.0),
        delay=np.full(s, 2.0), U=np.full(s, 0.5), D=np.full(s, 1.1), F=np.full(s, 0.05),
        params=BRIAN_ERA_PARAMS if exact else BEE_PARAMS, semantics=semantics, stp=exact,
        delay_rule="round", i_offset=np.full(n, 13.0), v_reset=np.full(n, 14.0), v_reset_per_spike=exact,
        meta={"builder": "single_neuron_spec", "synapse": synapse},
    )


def single_neuron_current(kind: str, steps: int, n: int, seed: int = 0) -> np.ndarray:
    """(steps, n) current (nA) added to i_offset = 13 nA through the noise input: ``constant`` 2.5 nA,
    ``step`` 0 then 3 nA from steps // 3, ``noisy`` 2.3 + N(0, 1) nA."""
    if kind == "constant":
        return np.full((steps, n), 2.5)
    if kind == "step":
        a = np.zeros((steps, n))
        a[steps // 3:] = 3.0
        return a
    if kind == "noisy":
        return 2.3 + np.random.default_rng(seed).standard_normal((steps, n))
    raise ValueError(f"kind={kind!r} is not allowed; choose one of {CURRENTS}")


def single_neuron_case(semantics: str, synapse: bool, current: str, steps: int = 200) -> Case:
    """Part 1 case: fixed constants (v_init 13.5 mV), the current as the supplied noise array, and
    for ``exact`` supplied reset draws U[13.8, 14.5] mV."""
    spec = single_neuron_spec(semantics, synapse)
    n = spec.n
    rng = np.random.default_rng(11)
    consts = TrialConstants(np.full(n, 13.5), spec.i_offset.copy(), spec.v_reset.copy())
    resets = rng.uniform(*spec.params.v_reset, (steps, n)) if semantics == "exact" else None
    setup = TrialSetup(seed=1, noise=single_neuron_current(current, steps, n, seed=7), constants=consts,
                       reset_draws=resets)
    return Case(f"{semantics}-{'synapse' if synapse else 'alone'}-{current}", spec, None, setup,
                np.zeros((steps, 0), dtype=np.int64))


# --------------------------------------------------------------------------------------------------
# part 2: full liquids


@functools.lru_cache(maxsize=None)
def square_teacher() -> np.ndarray:
    """The chapter-5 square's teacher joints (1000, 4) rad (our Baxter IK)."""
    from .robots.baxter import shape_joints

    return np.asarray(shape_joints("square"), dtype=np.float64)[:1000]


@functools.lru_cache(maxsize=None)
def square_spec() -> LiquidSpec:
    """Chapter-5 square liquid 0: the author's seeds (IJCNN2016
    BaxterArm_VREP_simulation_data/square/liqseeds.gzpickle) built as Bee builds a liquid (github
    ricardodeazambuja/Bee, BEE/src/BEE.c)."""
    return bee_liquid(SQUARE_LIQUID0)


@functools.lru_cache(maxsize=None)
def chapter3_spec() -> LiquidSpec:
    """The chapter-3 liquid with STP and Brian2's rounded delays (EE 1.5 ms -> 1 step)."""
    return brian_era_liquid(delay_rule="round")


def chapter3_active(code: PopulationCode, steps: int = 250) -> np.ndarray:
    """Chapter-3 input of line 1 (thesis section 3.2.3; the author's IJCNN2017
    2DofArm_simulation-Main.ipynb): destination every step, joints silent for 100 steps (the 200 ms
    proprioceptive delay) then theta(k - 100), the teacher torque tau(k - 1) (0 at k = 0)."""
    from .robots.planar2dof import teacher

    tch = teacher(1, 500.0)
    T = min(steps, len(tch.q))
    vals = np.full((T, 6), np.nan)
    vals[:, 0:2] = tch.xy[-1]
    k = np.arange(T)
    late = k >= 100
    vals[late, 2:4] = tch.q[k[late] - 100]
    vals[1:, 4:6] = tch.tau[: T - 1]
    vals[0, 4:6] = 0.0
    return code.indices(vals)


def liquid_case(semantics: str, steps: int | None = None, seed: int = 2024) -> Case:
    """Part 2 case: a 600-neuron liquid, a shared (steps, 600) N(0, 1) nA noise array, constants from
    ``trial_constants`` with ``seed`` and (for ``exact``) shared reset draws."""
    rng = np.random.default_rng(seed)
    if semantics == "bee":
        steps = 1000 if steps is None else steps
        spec, code = square_spec(), baxter_code()
        teach = square_teacher()
        bias, span = normalisation(teach)
        clean = code.indices(normalise(teach, bias, span))
        active = baxter_index_noise(clean, code, np.random.default_rng(seed + 1))[:steps]
        resets = None
    elif semantics == "exact":
        steps = 250 if steps is None else steps
        spec = chapter3_spec()
        from .robots.planar2dof import AUTHOR_TORQUE_RANGE

        code = arm2dof_code([AUTHOR_TORQUE_RANGE["tau1"][0], AUTHOR_TORQUE_RANGE["tau2"][0]],
                            [AUTHOR_TORQUE_RANGE["tau1"][1], AUTHOR_TORQUE_RANGE["tau2"][1]])
        active = chapter3_active(code, steps)
        resets = rng.uniform(*spec.params.v_reset, (steps, spec.n))
    else:
        raise ValueError(f"semantics={semantics!r} is not allowed; choose one of {SEMANTICS}")
    noise = rng.standard_normal((steps, spec.n)) * spec.params.i_noise
    consts = trial_constants(spec, np.random.default_rng(seed + 2))
    setup = TrialSetup(seed=seed, noise=noise, constants=consts, reset_draws=resets)
    return Case(f"{semantics}-liquid", spec, code, setup, active)


def run_case(backend: str, case: Case, record_v: bool = True, **options) -> TrialResult:
    """Reset and run an open-loop case on ``backend``."""
    sim = make_backend(backend, case.spec, case.code, **options)
    sim.reset(case.setup)
    return sim.run(case.active, record_v=record_v, filtered=True)


def compare_results(a: TrialResult, b: TrialResult) -> dict:
    """{spikes_equal, spike_diffs (neuron-steps), first_diff_step, max_dv_mV, n_spikes}."""
    sa, sb = np.asarray(a.spikes, bool), np.asarray(b.spikes, bool)
    diff = sa != sb
    out = {"spikes_equal": bool(sa.shape == sb.shape and not diff.any()), "spike_diffs": int(diff.sum()),
           "first_diff_step": int(np.nonzero(diff.any(1))[0][0]) if diff.any() else None,
           "n_spikes": (int(sa.sum()), int(sb.sum()))}
    if a.v is not None and b.v is not None:
        out["max_dv_mV"] = float(np.abs(np.asarray(a.v) - np.asarray(b.v)).max())
    return out


# --------------------------------------------------------------------------------------------------
# part 3: closed loop


@functools.lru_cache(maxsize=None)
def trained_square_readout(trials: int = 5, backend: str = "brian2", seed: int = 7) -> tuple:
    """(coef (4, 600), intercept (4,), bias, range_) of a Ridge(1) readout trained on ``trials``
    teacher-forced square trials of liquid 0 with index noise (thesis section 5.2.5; the author's IJCNN2016
    BEE_Simulator_ArmControl_VREP_LSM_LINEAR_REGRESSION.ipynb), on ``backend``."""
    spec, code = square_spec(), baxter_code()
    teach = square_teacher()
    bias, span = normalisation(teach)
    clean = code.indices(normalise(teach, bias, span))
    sim = make_backend(backend, spec, code)
    acc = RidgeAccumulator(1.0)
    for t in range(trials):
        sim.reset(TrialSetup(seed=seed + 100 * t))
        active = baxter_index_noise(clean, code, np.random.default_rng(seed + 100 * t + 1))
        res = sim.run(active, filtered=True)
        acc.partial_fit(*baxter_training_rows(res.filtered, teach, bias, span))
    r, _ = acc.readout()
    return r.coef_, r.intercept_, bias, span


def closed_loop_task(steps: int = 1000, mode: str = "single", n_liquids: int = 1) -> ClosedLoopTask:
    """The closed-loop square task with the trained readout (copies of it for ``n_liquids``; for
    ``monolithic`` one readout over the concatenated states, the copies' mean)."""
    coef, icpt, bias, span = trained_square_readout()
    readouts = [(coef, icpt)] * n_liquids
    if mode == "monolithic":
        readouts = [(np.tile(coef, (1, n_liquids)) / n_liquids, icpt)]
    return ClosedLoopTask(code=baxter_code(), readouts=readouts, bias=bias, range_=span,
                          start=square_teacher()[0], steps=steps, mode=mode)


def closed_loop_case(backend: str, steps: int = 1000, seed: int = 99, shared_noise: bool = True,
                     mode: str = "single", n_liquids: int = 1, **options):
    """One closed-loop square trial; with ``shared_noise`` the noise array and the constants come from
    ``seed`` (identical for every backend). Returns the ClosedLoopResult (spikes recorded)."""
    spec = square_spec()
    task = closed_loop_task(steps, mode, n_liquids)
    setups = []
    for li in range(n_liquids):
        s = seed + li
        if shared_noise:
            noise = np.random.default_rng(s).standard_normal((steps, spec.n)) * spec.params.i_noise
            setups.append(TrialSetup(seed=s, noise=noise, constants=trial_constants(spec, np.random.default_rng(s + 1))))
        else:
            setups.append(TrialSetup(seed=s))
    opts = dict(BACKEND_OPTIONS.get(backend, {}))
    opts.update(options)
    return backend_class(backend).closed_loop([spec] * n_liquids, task, setups, record_outputs=True,
                                              record_spikes=True, **opts)


# --------------------------------------------------------------------------------------------------
# part 4: statistics with independent noise


def firing_rate_hz(spikes: np.ndarray, dt_ms: float = 2.0) -> float:
    """Mean firing rate (Hz) of a (T, N) raster over all neurons."""
    s = np.asarray(spikes, bool)
    return float(s.mean() / (dt_ms * 1e-3))


def isi_cv(spikes: np.ndarray) -> float:
    """Mean over neurons with >= 3 spikes of the ISI coefficient of variation (std/mean, in steps);
    NaN when no neuron qualifies."""
    s = np.asarray(spikes, bool)
    cvs = []
    for j in range(s.shape[1]):
        t = np.nonzero(s[:, j])[0]
        if t.size >= 3:
            isi = np.diff(t).astype(float)
            cvs.append(isi.std() / isi.mean())
    return float(np.mean(cvs)) if cvs else float("nan")


def square_dtw(command: np.ndarray) -> float:
    """DTW cost (m) of the pen-tip XY of a commanded joint trajectory against the square, after
    translating the tip path to start at the square's first point (thesis sections 2.3.7 and 5.2.7)."""
    from .metrics import dtw
    from .robots.baxter import pen_tip
    from .tasks import shape_path

    ref = shape_path("square")
    tip = np.asarray(pen_tip(command))[:, :2]
    return float(dtw(ref, tip + (ref[0] - tip[0])))


def independent_statistics(backend: str, trials: int = 20, steps: int = 1000, seed0: int | None = None) -> dict:
    """Part 4: ``trials`` closed-loop square trials on ``backend`` with its own noise generator and
    seeds disjoint from other backends'; per-trial {rate_hz, isi_cv, dtw_m} arrays, neuron rates of
    all trials, and the seconds per trial."""
    if seed0 is None:
        seed0 = 10_000 + 1000 * (sum(map(ord, backend)) % 97)
    out = {"rate_hz": [], "isi_cv": [], "dtw_m": [], "neuron_rates_hz": [], "seconds": []}
    for t in range(trials):
        t0 = time.perf_counter()
        res = closed_loop_case(backend, steps=steps, seed=seed0 + t, shared_noise=False)
        out["seconds"].append(time.perf_counter() - t0)
        spk = res.spikes[0]
        out["rate_hz"].append(firing_rate_hz(spk))
        out["isi_cv"].append(isi_cv(spk))
        out["dtw_m"].append(square_dtw(res.command))
        out["neuron_rates_hz"].append(spk.mean(0) / 2e-3)
    return {k: np.asarray(v) for k, v in out.items()}


def ks_compare(a: np.ndarray, b: np.ndarray) -> dict:
    """Two-sample KS test {p, D} with effect sizes: Cohen's d (pooled SD) and the difference of
    means relative to the pooled SD's scale, plus both means."""
    from scipy.stats import ks_2samp

    a, b = np.asarray(a, float), np.asarray(b, float)
    r = ks_2samp(a, b)
    sp = np.sqrt(((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / (a.size + b.size - 2))
    d = float((a.mean() - b.mean()) / sp) if sp > 0 else 0.0
    return {"p": float(r.pvalue), "D": float(r.statistic), "cohen_d": d, "mean_a": float(a.mean()),
            "mean_b": float(b.mean()), "sd_a": float(a.std(ddof=1)), "sd_b": float(b.std(ddof=1))}


# --------------------------------------------------------------------------------------------------
# report (make equivalence)


def _reference_module():
    """The numpy reference simulator (:mod:`lsmarm.backends.reference`)."""
    from .backends import reference

    return reference


def _reference_run(ref, case: Case) -> TrialResult:
    from .readout import filter_states

    st = case.setup
    spikes, v = ref.step_trial(case.spec, case.code, case.active, st.constants, st.noise,
                               reset_draws=st.reset_draws, damage=st.damage)
    return TrialResult(spikes=spikes, filtered=filter_states(spikes, case.spec.params.dt), v=v)


def _fmt(x, p=3):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "**NO**"
    if isinstance(x, (float, np.floating)):
        return f"{x:.{p}g}"
    return str(x)


def raster_overlay_figure(results: dict, folder: Path, steps: int = 150, neurons: int = 120) -> list[Path]:
    """Raster overlay of the part-2 ``bee`` liquid: every backend's spikes over the first ``steps``
    steps of ``neurons`` neurons, drawn on top of each other (identical rasters coincide)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    styles = [dict(marker="|", s=28, color="C0", linewidths=1.0), dict(marker="o", s=7, facecolors="none",
                                                                     edgecolors="C3", linewidths=0.6),
              dict(marker="x", s=6, color="C2", linewidths=0.5)]
    for (name, res), st in zip(results.items(), styles):
        k, j = np.nonzero(res.spikes[:steps, :neurons])
        ax.scatter(k * 2.0, j, label=f"{name} ({k.size} spikes)", **st)
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("neuron")
    ax.set_title("bee liquid (square liquid 0), shared noise and input: raster overlay")
    ax.legend(loc="upper right", fontsize=8)
    paths = save_figure(fig, folder, "raster_overlay")
    return paths


def rate_histogram_figure(stats: dict, folder: Path) -> list[Path]:
    """Histograms of per-neuron firing rates (all part-4 trials pooled) and of the per-trial metrics,
    one colour per backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(14, 3.2))
    names = list(stats)
    allr = np.concatenate([np.ravel(stats[n]["neuron_rates_hz"]) for n in names])
    bins = np.linspace(0, max(1.0, allr.max()), 40)
    for i, n in enumerate(names):
        axes[0].hist(np.ravel(stats[n]["neuron_rates_hz"]), bins=bins, histtype="step", lw=1.5, color=f"C{i}",
                     label=n, density=True)
    axes[0].set_xlabel("neuron firing rate (Hz)")
    axes[0].set_ylabel("density")
    axes[0].legend(fontsize=8)
    for ax, key, lab in zip(axes[1:], ("rate_hz", "isi_cv", "dtw_m"),
                            ("trial mean rate (Hz)", "trial ISI CV", "square DTW cost (m)")):
        vals = np.concatenate([stats[n][key] for n in names])
        b = np.linspace(vals.min(), vals.max() + 1e-12, 12)
        for i, n in enumerate(names):
            ax.hist(stats[n][key], bins=b, histtype="step", lw=1.5, color=f"C{i}", label=n)
        ax.set_xlabel(lab)
    fig.suptitle("independent noise, 20 closed-loop square trials per backend")
    fig.tight_layout()
    paths = save_figure(fig, folder, "rate_histograms")
    return paths


def run_report(out: str | Path, names: Sequence[str] | None = None, trials: int = 20) -> Path:
    """Run parts 1-4 on the available backends and write ``<out>/report.md`` with the figures."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = available_backends(names or ("native", "brian2"))
    if not names:
        raise ValueError("no backend is available")
    t_start = time.perf_counter()
    ref = _reference_module()
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    lines = ["# Backend equivalence report", "",
             f"Backends: {', '.join(names)}" + ("; the numpy reference simulator (lsmarm.backends.reference)" if ref else ""),
             f"Generated {time.strftime('%Y-%m-%d %H:%M:%S')} by `python -m lsmarm.equivalence`.", ""]
    if "brian2" in names:
        from .backends.brian2 import resolve_target

        import brian2

        lines += [f"Brian2 {brian2.__version__}, runtime mode, target `{resolve_target('auto')}`.", ""]
    lines += ["Floating point: float64 everywhere; the remaining differences are the order of operations "
              "(Brian2 works in SI units with symbolically simplified expressions, the kernel in ms / mV / nA "
              "with precomputed propagators; synaptic sums in presynaptic-index order on both sides). They are "
              f"not hidden by a tolerance on spikes: spike steps must be identical, v within {V_TOL_MV:g} mV "
              f"(1e-9 V), commands within {COMMAND_TOL_RAD:g} rad.", ""]
    ok_all = True

    def pair_rows(case, results):
        nonlocal ok_all
        rows = []
        comps = list(pairs)
        if ref is not None:
            results = dict(results)
            results["reference"] = _reference_run(ref, case)
            comps += [(n, "reference") for n in names]
        for a, b in comps:
            c = compare_results(results[a], results[b])
            good = c["spikes_equal"] and c.get("max_dv_mV", 0.0) <= V_TOL_MV
            ok_all &= good
            rows.append(f"| {case.name} | {a} vs {b} | {c['n_spikes'][0]} | {_fmt(c['spikes_equal'])} | "
                        f"{_fmt(c.get('max_dv_mV'))} | {_fmt(good)} |")
        return rows, results

    head = ["| case | comparison | spikes | identical spike steps | max abs dv (mV) | pass |",
            "|---|---|---|---|---|---|"]
    # part 1
    lines += ["## 1. Single neuron (both semantics; constant / step / noisy current; with and without a synapse)", ""]
    lines += head
    for sem in SEMANTICS:
        for syn in (False, True):
            for cur in CURRENTS:
                case = single_neuron_case(sem, syn, cur)
                rows, _ = pair_rows(case, {n: run_case(n, case) for n in names})
                lines += rows
    # part 2
    lines += ["", "## 2. Full 600-neuron liquids, shared noise array and input sequence", "",
              "`bee`: chapter-5 square liquid 0, square teacher input with training index noise, 1000 steps. "
              "`exact`: chapter-3 liquid with STP and rounded delays (EE 1 step), chapter-3 line 1 input, 250 steps.", ""]
    lines += head
    bee_results = None
    times = {}
    for sem in SEMANTICS:
        case = liquid_case(sem)
        res = {}
        for n in names:
            t0 = time.perf_counter()
            res[n] = run_case(n, case)
            times[(sem, n)] = time.perf_counter() - t0
        rows, allres = pair_rows(case, res)
        lines += rows
        if sem == "bee":
            bee_results = allres
        rates = ", ".join(f"{n} {firing_rate_hz(r.spikes):.2f} Hz" for n, r in allres.items())
        lines += [f"| {case.name} | mean rates: {rates} | | | | |"]
    figs = raster_overlay_figure(bee_results, out)
    lines += ["", f"Raster overlay (bee liquid): `{figs[0].name}` / `{figs[1].name}`.", ""]
    # part 3
    lines += ["## 3. Closed-loop square trial, trained readout, shared noise (1000 steps, mode single)", "",
              "Readout: Ridge(1) on 5 teacher-forced square trials of liquid 0 (Brian2 backend), used by every backend.", "",
              "| comparison | identical rasters | max abs command diff (rad) | DTW a (m) | DTW b (m) | pass |",
              "|---|---|---|---|---|---|"]
    loops = {n: closed_loop_case(n) for n in names}
    if ref is not None:
        from .liquid import trial_constants as _tc

        spec = square_spec()
        task = closed_loop_task()
        noise = np.random.default_rng(99).standard_normal((1000, spec.n)) * spec.params.i_noise
        cmd, outs, spk = ref.closed_loop_reference([spec], task, [_tc(spec, np.random.default_rng(100))], [noise])

        class _R:
            pass

        r = _R()
        r.command, r.outputs, r.spikes = cmd, outs, spk
        loops["reference"] = r
    comps = list(pairs) + ([(n, "reference") for n in names] if ref is not None else [])
    for a, b in comps:
        same = all(np.array_equal(x, y) for x, y in zip(loops[a].spikes, loops[b].spikes))
        d = float(np.abs(loops[a].command - loops[b].command).max())
        good = same and d <= COMMAND_TOL_RAD
        ok_all &= good
        lines.append(f"| {a} vs {b} | {_fmt(same)} | {d:.3g} | {square_dtw(loops[a].command):.4f} | "
                     f"{square_dtw(loops[b].command):.4f} | {_fmt(good)} |")
    # part 4
    lines += ["", f"## 4. Independent noise, {trials} closed-loop square trials per backend", "",
              "Each backend's own noise generator, disjoint seeds. Two-sample KS test (pass: p > 0.01) with "
              "effect sizes (KS D, Cohen's d on the pooled SD).", ""]
    stats = {n: independent_statistics(n, trials=trials) for n in names}
    lines += ["| metric | " + " | ".join(f"{n} mean +- sd" for n in names) + " | comparison | KS D | p | Cohen's d | pass |",
              "|---|" + "---|" * len(names) + "---|---|---|---|---|"]
    for key, lab in (("rate_hz", "mean firing rate (Hz)"), ("isi_cv", "ISI CV"), ("dtw_m", "square DTW cost (m)")):
        for a, b in pairs or [(names[0], names[0])]:
            r = ks_compare(stats[a][key], stats[b][key])
            good = r["p"] > KS_ALPHA
            ok_all &= good
            cells = " | ".join(f"{stats[n][key].mean():.4g} +- {stats[n][key].std(ddof=1):.3g}" for n in names)
            lines.append(f"| {lab} | {cells} | {a} vs {b} | {r['D']:.3f} | {r['p']:.3g} | {r['cohen_d']:.3f} | {_fmt(good)} |")
    figs = rate_histogram_figure(stats, out)
    lines += ["", f"Rate histograms: `{figs[0].name}` / `{figs[1].name}`.", ""]
    # timings
    lines += ["## Timings (this run, wall clock on a shared 2-core machine)", "",
              "| backend | part-2 bee 1000 steps (s) | part-2 exact 250 steps (s) | part-4 closed-loop 1000 steps, median s/trial |",
              "|---|---|---|---|"]
    for n in names:
        lines.append(f"| {n} | {times[('bee', n)]:.3f} | {times[('exact', n)]:.3f} | {np.median(stats[n]['seconds']):.3f} |")
    if "brian2" in names:
        from .backends.brian2 import compile_report

        lines += ["", "Brian2 networks built in this run (first run = code generation, plus compilation when the "
                  "on-disk cache is cold; later trials reuse the network):", "",
                  "| semantics | neurons | liquids | target | build (s) | first run (s) | steps |", "|---|---|---|---|---|---|---|"]
        for r in compile_report():
            lines.append(f"| {r['semantics']} | {r['n']} | {r['liquids']} | {r['target']} | {r['build_s']:.2f} | "
                         f"{r['first_run_s']:.2f} | {r['first_run_steps']} |")
    lines += ["", f"**Overall: {'all parts pass' if ok_all else 'SOME CHECKS FAIL'}** "
              f"({time.perf_counter() - t_start:.0f} s).", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    (out / "report.json").write_text(json.dumps({"backends": names, "pass": bool(ok_all)}, indent=1))
    return path


def main(argv=None) -> int:
    """``python -m lsmarm.equivalence --out figures/equivalence [--backends native,brian2]``."""
    ap = argparse.ArgumentParser(description="Backend equivalence report (issue 4 parts 1-4)")
    ap.add_argument("--out", default="figures/equivalence", help="output folder (default figures/equivalence)")
    ap.add_argument("--backends", default="native,brian2", help="comma-separated backends (default native,brian2)")
    ap.add_argument("--trials", type=int, default=20, help="part-4 trials per backend (default 20)")
    a = ap.parse_args(argv)
    if a.trials < 3:
        ap.error("--trials must be >= 3")
    path = run_report(a.out, [b for b in a.backends.split(",") if b], a.trials)
    print(path.read_text())
    print(f"wrote {path}")
    ok = json.loads((path.parent / "report.json").read_text())["pass"]
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
