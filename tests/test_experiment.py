"""The experiment layer (lsmarm.experiment): declared configurations, conditions, chapter 5's results
against those written before the layer existed, and closed loops with a plant on every backend."""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from lsmarm import backends
from lsmarm.backends import ClosedLoopTask, TrialSetup
from lsmarm.backends.hostloop import run_stepwise
from lsmarm.experiment import ChapterConfig, Condition, param
from lsmarm.runner import child_seeds

from .helpers.digests import blas_signature, digests

BASELINE = json.loads((Path(__file__).parent / "data" / "regression_baseline.json").read_text())


@dataclass(frozen=True)
class _Cfg(ChapterConfig):
    n: int = param(3, "how many", low=1, high=10)
    sigma: float = param(1.0, "noise", unit="nA", low=0.0, high=5.0, low_open=True)
    mode: str = param("a", "which", choices=("a", "b"))
    shapes: tuple = param(("square",), "shapes", choices=("square", "circle"))
    flag: bool = param(False, "a switch")

    def check(self):
        if self.mode == "b" and self.n > 5:
            raise ValueError("mode='b' needs n <= 5")


@pytest.mark.parametrize("kw, msg", [
    ({"n": 0}, r"n=0 is out of range; allowed integers in \[1, 10\]"),
    ({"n": 2.5}, r"n=2.5 is out of range"),
    ({"n": True}, r"n=True must be a number"),
    ({"n": "3"}, r"n='3' must be a number"),
    ({"sigma": 0.0}, r"sigma=0.0 is out of range; allowed \(0, 5\] nA"),
    ({"sigma": float("nan")}, r"sigma=nan is out of range"),
    ({"sigma": float("inf")}, r"sigma=inf is out of range"),
    ({"mode": "c"}, r"mode='c' is not allowed; choose one of \('a', 'b'\)"),
    ({"shapes": ("hexagon",)}, r"shapes=\['hexagon'\] has unknown shapes \['hexagon'\]"),
    ({"shapes": "square"}, r"shapes='square' must be a sequence"),
    ({"shapes": ()}, r"must hold at least 1"),
    ({"shapes": ("square", "square")}, r"repeats an element"),
    ({"flag": 1}, r"flag=1 must be True or False"),
    ({"mode": "b", "n": 6}, r"mode='b' needs n <= 5"),
])
def test_declared_fields_refuse_bad_values_by_name(kw, msg):
    with pytest.raises(ValueError, match=msg):
        _Cfg(**kw)


def test_declared_fields_convert_and_round_trip():
    c = _Cfg(n=np.int64(4), sigma=2, shapes=["circle", "square"])
    assert type(c.n) is int and type(c.sigma) is float and c.shapes == ("circle", "square")
    assert c.to_dict() == {"n": 4, "sigma": 2.0, "mode": "a", "shapes": ["circle", "square"], "flag": False}
    assert c.replace(n=5).n == 5
    with pytest.raises(ValueError, match=r"unknown configuration field\(s\) \['m'\]"):
        c.replace(m=1)
    with pytest.raises(ValueError, match="n=11"):
        c.replace(n=11)
    assert c.folder_name("x") == _Cfg(n=4, sigma=2.0, shapes=("circle", "square")).folder_name("x")
    assert c.folder_name("x") != c.replace(flag=True).folder_name("x")
    assert [name for name, _, _ in _Cfg.params()] == ["n", "sigma", "mode", "shapes", "flag"]


def test_a_declaration_with_a_bad_default_is_refused():
    with pytest.raises(ValueError, match="default=0 is out of range"):
        param(0, "x", low=1)


def test_condition_names():
    assert Condition("train", shape="square", liquid=3).name == "train-square-L3"
    assert Condition(shape="square", mode="parallel").name == "square-parallel"
    assert Condition(shape="square", mode="modular", tags=(("noise", 1.5),)).name == "square-modular-noise-1.5"
    assert Condition(shape="square", mode="modular", level=25.0).name == "square-modular-25"
    assert Condition(tags=(("set", "B"),)).tag("set") == "B"
    with pytest.raises(ValueError, match="stage='tests'"):
        Condition("tests")


def test_child_seeds_are_seed_sequence_spawns():
    assert child_seeds(7, 3) == [int(s.generate_state(1, dtype=np.uint32)[0])
                                 for s in np.random.SeedSequence(7).spawn(3)]
    assert child_seeds(7, 0) == []


def test_chapter5_gives_the_results_written_before_the_experiment_layer(tmp_path):
    """Three reduced chapter-5 runs (trained readouts on two shape sets, and the author's readouts when
    the author's data is here) store, bit for bit, what chapters/ch5/experiment.py stored before it was
    rewritten on the experiment layer (tests/data/regression_baseline.json). Trained readouts come out
    of BLAS, so those runs are compared only on the BLAS kernel that wrote the baseline."""
    import os

    from chapters.ch5 import experiment
    from chapters.ch5.config import Ch5Config

    configs = []
    if blas_signature() == BASELINE["blas"]:
        configs += [Ch5Config(shapes=("square",), train_trials=2, test_trials=2, steps=60, n_liquids=2,
                              large_trials=0),
                    Ch5Config(shapes=("triangle", "circle"), train_trials=3, test_trials=3, steps=120, n_liquids=3,
                              seed=5, large_trials=0)]
    author = os.environ.get("LSMARM_AUTHOR_DATA")
    if author and Path(author).exists():
        configs.append(Ch5Config(shapes=("square",), readouts="author", test_trials=2, steps=100, large_trials=0))
    if not configs:
        pytest.skip(f"nothing comparable here: the baseline's readouts were fitted by BLAS {BASELINE['blas']} "
                    f"(this machine: {blas_signature()}) and the author's data is absent")
    for cfg in configs:
        experiment.run(cfg, out=tmp_path, workers=1, progress=False, author_data=author)
    got = digests(tmp_path)
    prefixes = {k.split("/")[0] for k in got}
    want = {k: v for k, v in BASELINE["ch5"].items() if k.split("/")[0] in prefixes}
    assert len(want) >= 10 and got.keys() == want.keys()
    assert got == want


# --------------------------------------------------------------------------------------------------
# closed loops with a plant


def _torque_task(steps=150, seed=3):
    from lsmarm.encoding import arm2dof_code
    from lsmarm.robots.planar2dof import AUTHOR_TORQUE_RANGE, ReachInputMap, TorquePlant, teacher

    lo = [AUTHOR_TORQUE_RANGE["tau1"][0], AUTHOR_TORQUE_RANGE["tau2"][0]]
    hi = [AUTHOR_TORQUE_RANGE["tau1"][1], AUTHOR_TORQUE_RANGE["tau2"][1]]
    code = arm2dof_code(lo, hi)
    tch = teacher(1, 500.0)
    rng = np.random.default_rng(seed)
    readout = (rng.normal(0.0, 0.05, (2, 600)), np.zeros(2))
    return ClosedLoopTask(code=code, readouts=[readout], bias=np.zeros(2), range_=np.ones(2), start=np.zeros(2),
                          steps=steps, mode="single", plant=TorquePlant(tch.q[0]),
                          input_map=ReachInputMap(np.tile(tch.xy[-1], (steps, 1)), delay_steps=100))


def _shared_setup(spec, steps, seed=21):
    from lsmarm.backends.native import draw_noise, draw_resets
    from lsmarm.liquid import trial_constants

    return TrialSetup(seed=seed, noise=draw_noise(seed, steps, spec.n, spec.params.i_noise),
                      reset_draws=draw_resets(seed, steps, spec.n, spec.params.v_reset),
                      constants=trial_constants(spec, np.random.default_rng(seed)))


@pytest.fixture(scope="module")
def chapter3_loops():
    from lsmarm.equivalence import chapter3_spec

    spec = chapter3_spec()
    steps = 150
    out = {}
    # the native kernel's own closed_loop runs this task in its C++ fast path (tests/test_torque_loop.py); here
    # its host path, whose readout is numpy's, like the other two
    out["native"] = run_stepwise(backends.get("native"), [spec], _torque_task(steps), [_shared_setup(spec, steps)],
                                 record_outputs=True, record_spikes=True)
    for name in ("reference", "brian2"):
        out[name] = backends.get(name).closed_loop([spec], _torque_task(steps), [_shared_setup(spec, steps)],
                                                   record_outputs=True, record_spikes=True)
    return out


def test_torque_plant_loop_runs_through_the_host_path(chapter3_loops):
    """A Python-written planar-arm torque plant with chapter 3's inputs (targets, delayed joints, the
    fed-back torque) closes the loop on the native kernel through the generic host path."""
    r = chapter3_loops["native"]
    assert r.command.shape == (151, 2) and r.state.shape == (151, 4)
    assert np.array_equal(r.command[0], [0.0, 0.0])
    assert np.array_equal(r.state[1], r.state[0])  # the step-0 torque never drives the arm
    assert np.abs(r.state[-1, :2] - r.state[0, :2]).max() > 1e-3  # the arm moved
    assert 5 < r.spikes[0].mean() / 0.002 < 200  # Hz: the liquid is alive
    np.testing.assert_allclose(r.outputs[:, 0], r.command[1:], rtol=0, atol=0)


@pytest.mark.parametrize("other", ["brian2", "reference"])
def test_torque_plant_loop_is_spike_identical_across_backends(chapter3_loops, other):
    """With shared noise and reset draws, Brian2 and the numpy reference give the native host path's
    spikes, torques and arm states exactly (STP on, exact integration)."""
    a, b = chapter3_loops["native"], chapter3_loops[other]
    assert np.array_equal(a.spikes[0], b.spikes[0])
    assert np.array_equal(a.command, b.command)
    assert np.array_equal(a.state, b.state)


def test_torque_plant_matches_the_arm_simulator():
    from lsmarm.robots.planar2dof import TorquePlant, simulate

    rng = np.random.default_rng(0)
    tau = rng.normal(0, 2, (30, 2))
    plant = TorquePlant([0.3, 1.2])
    states = [plant.reset()] + [plant.step(k, tau[k]) for k in range(30)]
    q, qd = simulate([0.3, 1.2], [0, 0], tau[1:])  # step 0 does not drive the arm
    assert np.array_equal(np.array(states)[1:, :2], q)
    assert np.array_equal(np.array(states)[1:, 2:], qd)


def test_reach_input_map_silences_the_joints_for_the_delay():
    from lsmarm.robots.planar2dof import ReachInputMap

    m = ReachInputMap(np.array([[0.1, 0.2]]), delay_steps=2)
    s0 = np.array([0.5, 1.0, 0.0, 0.0])
    m.reset(s0)
    v0 = m.values(0, s0, np.zeros(2))
    assert np.array_equal(v0[:2], [0.1, 0.2]) and np.isnan(v0[2:4]).all() and np.array_equal(v0[4:], [0, 0])
    assert np.isnan(m.values(1, s0 + 1, np.ones(2))[2:4]).all()
    # at k = 2 the state given at k = 1, i.e. the arm after step 1 - 1 = 0 (the author's teta[k - d])
    assert np.array_equal(m.values(2, s0 + 2, np.ones(2))[2:4], s0[:2] + 1)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_reach_input_map_joints_are_the_authors_list(delay):
    """The joints at step k are the author's ``teta[k - delay]`` (IJCNN2017 test notebooks): his list starts
    with the start pose when the delay is 0, gains the start at the end of step 0 (the step-0 output never
    drives the arm) and the arm's state after every later step."""
    from lsmarm.robots.planar2dof import ReachInputMap

    rng = np.random.default_rng(delay)
    states = rng.normal(size=(12, 4))  # states[k]: the arm before step k's torque acts
    m = ReachInputMap(np.array([[0.1, 0.2]]), delay_steps=delay)
    m.reset(states[0])
    teta = [states[0, :2]] if delay == 0 else []
    for k in range(11):
        got = m.values(k, states[k], np.zeros(2))[2:4]
        if k >= delay:
            assert np.array_equal(got, teta[k - delay])
        else:
            assert np.isnan(got).all()
        teta.append(states[k + 1, :2] if k > 0 else states[0, :2])  # the author: start at step 0, then after each step
        if k == 0:
            states[1] = states[0]  # step 0 leaves the arm where it is


def test_baxter_host_path_matches_the_kernels_fast_path():
    """The native kernel's C++ Baxter loop and the generic host path give the same spikes and the same
    commands bit for bit (the host loop sums the readout's dot products as the kernel does)."""
    from lsmarm.equivalence import closed_loop_task, square_spec

    spec = square_spec()
    task = closed_loop_task(200, "parallel", 2)
    setups = [TrialSetup(seed=5), TrialSetup(seed=6)]
    NB = backends.get("native")
    fast = NB.closed_loop([spec, spec], task, setups, record_spikes=True)
    host = run_stepwise(NB, [spec, spec], task, setups, record_spikes=True)
    for a, b in zip(fast.spikes, host.spikes):
        assert np.array_equal(a, b)
    assert np.array_equal(fast.command, host.command)


def test_bad_plant_and_input_map_are_refused():
    from lsmarm.encoding import baxter_code

    kw = dict(code=baxter_code(), readouts=[], bias=np.zeros(4), range_=np.ones(4), start=np.zeros(4), steps=3)
    with pytest.raises(ValueError, match="plant must be a Plant"):
        ClosedLoopTask(plant=object(), **kw)
    with pytest.raises(ValueError, match="input_map must be an InputMap"):
        ClosedLoopTask(input_map=lambda k, s, f: s, **kw)
    with pytest.raises(ValueError, match="steps=0"):
        ClosedLoopTask(**{**kw, "steps": 0})


def test_declared_fields_property_based():
    """Any value for any declared field gives a valid configuration or a ValueError that names the field
    (never another exception); a valid one round-trips through to_dict."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from chapters.ch5.config import Ch5Config

    names = [n for n, _, _ in Ch5Config.params()]
    values = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 20, 10 ** 20), st.floats(allow_nan=True),
                       st.text(max_size=12), st.lists(st.sampled_from(["square", "circle", "x", 3]), max_size=4),
                       st.complex_numbers(), st.tuples(st.integers(), st.floats()))

    @settings(max_examples=300, deadline=None)
    @given(st.sampled_from(names), values)
    def check(name, value):
        try:
            cfg = Ch5Config(**{name: value})
        except ValueError as e:
            assert name in str(e) or "readouts='author'" in str(e) or "large_trials" in str(e)
        else:
            assert Ch5Config(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in cfg.to_dict().items()}) == cfg

    check()


class _Recorder:
    """A training input function that records the first draw of every rng it is given."""

    def __init__(self, active):
        self.active, self.firsts = active, []

    def __call__(self, rng):
        self.firsts.append(rng.integers(0, 2 ** 62))
        return self.active


def test_teacher_forcing_input_noise_shared_or_per_liquid():
    """``shared``: every liquid of a training trial gets the one input draw; ``per-liquid``: liquid l gets
    its own from ``child_seeds(input seed, L)[l]``, which changes the monolithic fit; one liquid: the same."""
    from lsmarm.equivalence import closed_loop_task, square_spec
    from lsmarm.experiment import TeacherForcing, fit_readout
    from lsmarm.readout import RidgeAccumulator

    spec = square_spec()
    code = closed_loop_task(10, "parallel", 2).code
    rng = np.random.default_rng(0)
    active = code.indices(rng.uniform(0, 1, (60, 4)))
    y = rng.normal(size=(59, 4))
    rows = lambda f: (f[1:], y)  # noqa: E731
    fits = {}
    for how in ("shared", "per-liquid"):
        rec = _Recorder(active)
        tf = TeacherForcing(specs=[spec, spec], code=code, trials=2, inputs=rec, rows=rows,
                            estimator=RidgeAccumulator, input_noise=how)
        fits[how] = fit_readout(tf, 11)
        s = child_seeds(11, 2)
        input_seeds = [child_seeds(t, 3)[2] for t in s]
        want = ([np.random.default_rng(k).integers(0, 2 ** 62) for k in input_seeds] if how == "shared" else
                [np.random.default_rng(j).integers(0, 2 ** 62) for k in input_seeds for j in child_seeds(k, 2)])
        assert rec.firsts == want
    assert fits["shared"]["coef"].shape == (4, 1200)
    one = {how: fit_readout(TeacherForcing(specs=[spec], code=code, trials=2, inputs=_Recorder(active), rows=rows,
                                           input_noise=how), 11) for how in ("shared", "per-liquid")}
    assert np.array_equal(one["shared"]["coef"], one["per-liquid"]["coef"])
    with pytest.raises(ValueError, match=r"input_noise='each' is not allowed"):
        TeacherForcing(specs=[spec], code=code, trials=1, inputs=rec, rows=rows, input_noise="each")


# --------------------------------------------------------------------------------------------------
# open-loop (teacher-forced) test trials


class _Rows:
    """An estimator that keeps the training rows it is given (and fits nothing)."""

    seen: list = []

    def __init__(self):
        _Rows.seen = []

    def partial_fit(self, X, y):
        _Rows.seen.append(np.array(X))

    def readout(self):
        from types import SimpleNamespace

        return SimpleNamespace(coef_=np.zeros((1, 1)), intercept_=np.zeros(1)), {"r2": 0.0, "rmse": 0.0, "n_rows": 0}


def _open_loop_pieces(steps=60):
    from lsmarm.equivalence import closed_loop_task, square_spec

    spec = square_spec()
    code = closed_loop_task(10, "parallel", 2).code
    rng = np.random.default_rng(4)
    clean = code.indices(rng.uniform(0, 1, (steps, 4)))

    def inputs(r):  # the teacher's indices with one index of input noise per step, drawn from the trial's rng
        a = clean.copy()
        a[:, 0] = np.clip(a[:, 0] + r.integers(-1, 2, steps), 0, code.group_size - 1)
        return a

    coef = rng.normal(0.0, 0.1, (3, 2 * spec.n))
    return spec, code, inputs, (coef, rng.normal(size=3))


def test_an_open_loop_trial_is_the_training_trial_of_its_seed():
    """run_open_loop(seed s) drives the liquids as a training trial of seed s (the same filtered states, rows
    for rows), and its output is the readout applied to them at every step."""
    from lsmarm.experiment import OpenLoop, TeacherForcing, fit_readout, run_open_loop

    spec, code, inputs, (coef, icpt) = _open_loop_pieces()
    for how in ("shared", "per-liquid"):
        tf = TeacherForcing(specs=[spec, spec], code=code, trials=1, inputs=inputs, rows=lambda f: (f, f[:, :1]),
                            estimator=_Rows, input_noise=how)
        fit_readout(tf, 17)
        s = child_seeds(17, 1)[0]
        res = run_open_loop(OpenLoop([spec, spec], code, inputs, (coef, icpt), input_noise=how), s)
        X = np.hstack(res.filtered)
        assert np.array_equal(X, _Rows.seen[0])
        np.testing.assert_allclose(res.output, X @ coef.T + icpt, rtol=1e-12, atol=1e-12)
        assert res.output.shape == (60, 3) and len(res.spikes) == 2 and res.spikes[0].dtype == bool
        if how == "shared":
            again = run_open_loop(OpenLoop([spec, spec], code, inputs, (coef, icpt)), s)
            assert np.array_equal(again.output, res.output)
            other = run_open_loop(OpenLoop([spec, spec], code, inputs, (coef, icpt)), s + 1)
            assert not np.array_equal(other.output, res.output)
            shared = res
    assert not np.array_equal(shared.filtered[1], res.filtered[1])  # per-liquid: liquid 1's own input noise


def test_an_open_loop_trial_takes_damage_and_refuses_a_bad_readout():
    from lsmarm.experiment import OpenLoop, run_open_loop
    from lsmarm.liquid import Damage

    spec, code, inputs, (coef, icpt) = _open_loop_pieces()
    alive = np.ones(spec.n, dtype=bool)
    alive[:50] = False
    res = run_open_loop(OpenLoop([spec], code, inputs, (coef[:, :spec.n], icpt), damage=[Damage(neuron_alive=alive)]),
                        5)
    intact = run_open_loop(OpenLoop([spec], code, inputs, (coef[:, :spec.n], icpt)), 5)
    assert not res.spikes[0][:, :50].any() and intact.spikes[0][:, :50].any()
    with pytest.raises(ValueError, match=r"readout must be \(coef \(J, 600\)"):
        run_open_loop(OpenLoop([spec], code, inputs, (coef, icpt)), 5)
    with pytest.raises(ValueError, match="damage must hold one entry per liquid"):
        run_open_loop(OpenLoop([spec], code, inputs, (coef[:, :spec.n], icpt), damage=[None, None]), 5)
    with pytest.raises(ValueError, match="input_noise='each' is not allowed"):
        OpenLoop([spec], code, inputs, (coef, icpt), input_noise="each")


def test_an_experiment_runs_open_loop_conditions_beside_closed_loop_ones(tmp_path):
    """Experiment.run trains a readout, then runs one open-loop condition (Experiment.trial gives an OpenLoop)
    and one closed-loop condition; the stored open-loop records are the default record (the readout's output)
    and each is a pure function of (configuration, seed)."""
    from lsmarm.equivalence import closed_loop_task
    from lsmarm.experiment import Ensemble, Experiment, OpenLoop, TeacherForcing, test_trial
    from lsmarm.readout import RidgeAccumulator
    from lsmarm.runner import trial_seed

    spec, code, inputs, _ = _open_loop_pieces()
    y = np.random.default_rng(1).normal(size=(60, 4))

    @dataclass(frozen=True)
    class Cfg(ChapterConfig):
        test_trials: int = param(3, "trials", low=1, high=10)
        seed: int = param(0, "root seed", low=0, high=100)

    class Exp(Experiment):
        prefix = "open-loop-test"

        def training_conditions(self):
            return [Condition("train", mode="single")]

        def training(self, condition):
            return TeacherForcing(specs=[spec], code=code, trials=2, inputs=inputs, rows=lambda f: (f, y),
                                  estimator=RidgeAccumulator)

        def test_conditions(self):
            return [Condition(shape="square", mode="single", tags=(("open", "loop"),)),
                    Condition(shape="square", mode="single")]

        def trial(self, condition, trial, seed):
            if condition.tag("open"):
                return OpenLoop([spec], code, inputs, self.readouts[Condition("train", mode="single")].pair())
            return super().trial(condition, trial, seed)

        def ensemble(self, condition, trial, seed):
            return Ensemble([spec], closed_loop_task(40, "single"))

    r = Exp(Cfg()).run(tmp_path, workers=1, progress=False)
    ro = r.readout(mode="single")
    assert ro.coef.shape == (4, spec.n)
    open_c = [c for c in r.tests if c.tag("open")][0]
    recs = r.tests[open_c]
    assert sorted(recs) == [0, 1, 2] and set(recs[0]) == {"output"} and recs[0]["output"].shape == (60, 4)
    assert set(r.test(shape="square", mode="single", tags=())[0]) == {"command"}
    again = test_trial(r.experiment, open_c, 2, trial_seed(r.store.experiment, open_c.name, 2, 0))  # seed_key None
    assert np.array_equal(again["output"], recs[2]["output"])
    assert not np.array_equal(recs[0]["output"], recs[1]["output"])
