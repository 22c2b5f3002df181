"""The validators at the edges (issue #15 items 4-5): LIFParams, ConnectionParams, LiquidSpec, TrialSetup
(check_setup), readouts and closed-loop tasks refuse non-finite, out-of-range and wrongly typed values with a
ValueError naming the field and the allowed range; random values (hypothesis) give either a valid object or
that ValueError, never another exception."""

import dataclasses
import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lsmarm import params as P
from lsmarm.backends.protocol import ClosedLoopTask, TrialSetup, check_setup
from lsmarm.encoding import baxter_code
from lsmarm.liquid import LiquidSpec, TrialConstants, maass_liquid
from lsmarm.params import BEE_PARAMS, ConnectionParams, LIFParams
from lsmarm.readout import LinearReadout

LIF_FIELDS = [f.name for f in dataclasses.fields(LIFParams)]
SCALARS = ["tau_m", "cm", "tau_syn_E", "tau_syn_I", "v_rest", "v_thresh", "tau_refrac_E", "tau_refrac_I", "i_noise",
           "dt"]
PAIRS = ["v_reset", "v_init", "i_offset"]
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _leading_name(msg: str) -> str:
    """The field a message starts with: ``dt=...``, ``v_reset[1]=...``, ``weight must ...``."""
    m = re.match(r"([A-Za-z_][\w.]*)", msg)
    return m.group(1) if m else ""


# --------------------------------------------------------------------------------------------------
# the examples


@pytest.mark.parametrize("kw, words", [
    ({"dt": "2"}, ["dt must be a real number", "str"]),
    ({"dt": True}, ["dt must be a real number", "bool"]),
    ({"tau_m": 1 + 2j}, ["tau_m must be a real number", "complex"]),
    ({"cm": 1e-305}, ["cm=1e-305", "allowed [0.001, 1000] nF"]),
    ({"i_noise": 1e308}, ["i_noise=1e+308", "allowed [0, 1000] nA"]),
    ({"i_offset": (0.0, 1e308)}, ["i_offset[1]", "allowed [-1000, 1000] nA"]),
    ({"tau_syn_E": math.inf}, ["tau_syn_E=inf", "allowed (0.01, 10000] ms"]),
    ({"dt": 1e-9}, ["dt=1e-09", "allowed [0.001, 100] ms"]),
    ({"v_init": "ab"}, ["v_init must be a (low, high) pair"]),
    ({"v_reset": (13.0, "14")}, ["v_reset[1] must be a real number"]),
])
def test_lif_params_refuse_by_name(kw, words):
    with pytest.raises(ValueError) as e:
        LIFParams(**kw)
    for w in words:
        assert w in str(e.value)


def test_lif_params_store_floats():
    p = LIFParams(tau_m=20, dt=np.float32(0.5), v_reset=[13, 14], i_offset=np.array([1, 2]))
    assert type(p.tau_m) is float and p.tau_m == 20.0 and type(p.dt) is float and p.dt == 0.5
    assert p.v_reset == (13.0, 14.0) and all(type(x) is float for x in p.v_reset + p.i_offset)
    assert LIFParams() == BEE_PARAMS and hash(LIFParams()) == hash(BEE_PARAMS)


def test_connection_params_refuse_by_name():
    with pytest.raises(ValueError, match=r"A\[EE\]=1e\+308 is out of range; allowed \[-100000, 100000\] nA"):
        ConnectionParams(A={"EE": 1e308, "EI": 1.0, "IE": -1.0, "II": -1.0})
    with pytest.raises(ValueError, match=r"delay\[EI\] must be a number, got NaN"):
        ConnectionParams(delay={"EE": 1.0, "EI": math.nan, "IE": 1.0, "II": 1.0})
    with pytest.raises(ValueError, match="U must be a dict"):
        ConnectionParams(U=[0.1, 0.2, 0.3, 0.4])
    with pytest.raises(ValueError, match="lam must be a real number"):
        ConnectionParams(lam="1.2")


@pytest.fixture(scope="module")
def small():
    return maass_liquid((3, 2, 2), rng=4, stp=True, semantics="exact")


@pytest.mark.parametrize("field, value, words", [
    ("delay", "nan", ["delay contains NaN"]),
    ("weight", "complex", ["weight must be a real", "complex"]),
    ("weight", "huge", ["weight[0]=1e+308 is out of range", "allowed [-100000, 100000] nA"]),
    ("weight", "-huge", ["weight[0]=-1e+308 is out of range"]),
    ("pre", "float", ["pre must be an integer array", "float64"]),
    ("post", "float", ["post must be an integer array"]),
    ("inhibitory", "float", ["inhibitory must be a bool array"]),
    ("positions", "inf", ["positions", "out of range"]),
    ("U", "huge", ["U[0]", "allowed [0, 10]"]),
    ("i_offset", "huge", ["i_offset[0]=1e+308", "allowed [-1000, 1000] nA"]),
    ("v_reset", "above", ["v_reset[0]=16.0 is out of range", "allowed [-1000, 15] mV"]),
    ("stp", "int", ["stp must be True or False"]),
    ("semantics", "int", ["semantics=3 is not allowed"]),
    ("params", "dict", ["params must be a LIFParams"]),
])
def test_liquid_spec_refuses_by_name(small, field, value, words):
    s = small.n_synapses
    new = {
        "nan": lambda a: np.where(np.arange(a.size) == 1, np.nan, a),
        "complex": lambda a: a.astype(complex) + 1j,
        "huge": lambda a: np.where(np.arange(a.size) == 0, 1e308, a),
        "-huge": lambda a: np.where(np.arange(a.size) == 0, -1e308, a),
        "float": lambda a: a.astype(float),
        "inf": lambda a: np.where(np.arange(a.size).reshape(a.shape) == 2, np.inf, a),
        "above": lambda a: np.full(a.shape, 16.0),
        "int": lambda a: 3 if field == "semantics" else 1,
        "dict": lambda a: {"dt": 2.0},
    }[value]
    cur = getattr(small, field)
    if field in ("i_offset", "v_reset") and cur is None:
        cur = np.zeros(small.n)
    with pytest.raises(ValueError) as e:
        small.replace(**{field: new(np.asarray(cur) if isinstance(cur, np.ndarray) else cur)})
    for w in words:
        assert w in str(e.value)
    assert s == small.n_synapses


def test_liquid_spec_keeps_valid_inputs_bit_for_bit(small):
    """Lists and integer arrays still convert as before (the checksum guards the project's liquids)."""
    again = small.replace(pre=small.pre.astype(np.int32).tolist(), inhibitory=small.inhibitory.astype(np.uint8),
                          weight=small.weight.tolist())
    assert again.checksum() == small.checksum()
    assert again.inhibitory.dtype == bool and again.pre.dtype == np.int64


def test_trial_setup_ranges(small):
    n = small.n
    with pytest.raises(ValueError, match=r"setup.noise_sigma=1e\+308 is out of range; allowed \[0, 1000\] nA"):
        check_setup(TrialSetup(seed=1, noise_sigma=1e308), small)
    with pytest.raises(ValueError, match=r"setup.noise contains 1e\+300, out of range; allowed \[-100000, 100000\] nA"):
        check_setup(TrialSetup(seed=1, noise=np.full((3, n), 1e300)), small)
    with pytest.raises(ValueError, match="setup.reset_draws contains NaN"):
        check_setup(TrialSetup(seed=1, reset_draws=np.full((3, n), np.nan)), small)
    ok = np.full(n, 14.0)
    for k, bad, words in (("v_init", 1e4, "allowed [-1000, 1000] mV"), ("i_offset", -2e3, "allowed [-1000, 1000] nA"),
                          ("v_reset", 15.5, "allowed [-1000, 15] mV")):
        c = {"v_init": ok, "i_offset": ok, "v_reset": ok}
        c[k] = np.full(n, bad)
        with pytest.raises(ValueError) as e:
            check_setup(TrialSetup(seed=1, constants=TrialConstants(**c)), small)
        assert f"setup.constants.{k}" in str(e.value) and words in str(e.value)


def test_readouts_and_tasks_bounded(bee_spec):
    with pytest.raises(ValueError, match=r"coef contains 1e\+308, out of range; allowed \[-1e\+09, 1e\+09\]"):
        LinearReadout.from_arrays(np.full((4, 600), 1e308), np.zeros(4))
    with pytest.raises(ValueError, match="intercept contains NaN"):
        LinearReadout.from_arrays(np.zeros((4, 600)), np.full(4, np.nan))
    with pytest.raises(ValueError, match="coef must be a real"):
        LinearReadout.from_arrays(np.zeros((4, 600), complex), np.zeros(4))
    code = baxter_code()
    task = ClosedLoopTask(code=code, readouts=[(np.full((4, 600), 1e308), np.zeros(4))], bias=np.zeros(4),
                          range_=np.ones(4), start=np.zeros(4), steps=10, mode="single")
    with pytest.raises(ValueError, match=r"task.readouts\[0\] coef contains 1e\+308"):
        task.check([bee_spec])
    task = dataclasses.replace(task, readouts=[(np.zeros((4, 600)), np.zeros(4))], range_=np.full(4, 1e300))
    with pytest.raises(ValueError, match=r"task.range_ contains 1e\+300, out of range"):
        task.check([bee_spec])


def test_every_project_liquid_is_valid(bee_spec, brian_era_spec):
    """The builders' liquids pass the checks (they are built in the fixtures; rebuilt here through
    replace, which validates again)."""
    from lsmarm.equivalence import square_spec

    for spec in (bee_spec, brian_era_spec, square_spec(), maass_liquid(rng=0, stp=True, semantics="exact")):
        assert spec.replace().checksum() == spec.checksum()


# --------------------------------------------------------------------------------------------------
# property-based: valid object or a ValueError naming the field, never another exception

_junk = st.one_of(st.none(), st.text(max_size=4), st.booleans(), st.complex_numbers(allow_nan=True),
                  st.lists(st.floats(), max_size=3), st.just(object()), st.just(np.float32(1.5)),
                  st.just(np.int64(3)), st.just(np.bool_(True)), st.dictionaries(st.text(max_size=2), st.integers(),
                                                                                  max_size=2))
_number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**400, 10**400),
                    st.floats(-2e3, 2e3), st.floats(0, 50), st.sampled_from([0.0, 0.001, 0.01, 1e-305, 1e308, -0.0]))
_value = st.one_of(_number, _junk)
_pair = st.one_of(st.tuples(_value, _value), st.tuples(st.floats(-50, 50), st.floats(-50, 50)), _value,
                  st.lists(_number, max_size=3))


def _check_lif(p: LIFParams) -> None:
    for name in SCALARS:
        assert type(getattr(p, name)) is float and math.isfinite(getattr(p, name))
    for name in PAIRS:
        lo, hi = getattr(p, name)
        assert type(lo) is float and type(hi) is float and lo <= hi
    assert P.TIME_CONSTANT_MS[0] < p.tau_m <= P.TIME_CONSTANT_MS[1]
    assert P.CAPACITANCE_NF[0] <= p.cm <= P.CAPACITANCE_NF[1]
    assert P.TIME_STEP_MS[0] <= p.dt <= P.TIME_STEP_MS[1]
    assert p.v_rest < p.v_thresh <= P.VOLTAGE_MV[1] and p.v_reset[1] <= p.v_thresh
    assert 0.0 <= p.i_noise <= P.NOISE_SIGMA_NA[1]
    assert P.CURRENT_NA[0] <= p.i_offset[0] and p.i_offset[1] <= P.CURRENT_NA[1]


@SETTINGS
@given(st.dictionaries(st.sampled_from(SCALARS), _value, max_size=4),
       st.dictionaries(st.sampled_from(PAIRS), _pair, max_size=2))
def test_lif_params_random_values(scalars, pairs):
    kw = {**scalars, **pairs}
    try:
        p = LIFParams(**kw)
    except ValueError as e:
        assert _leading_name(str(e)).split("[")[0] in LIF_FIELDS, str(e)
        return
    _check_lif(p)


@SETTINGS
@given(st.sampled_from(["C", "A", "U", "D", "F", "delay", "lam", "cutoff", "weight_sd"]),
       st.one_of(_value, st.dictionaries(st.sampled_from(P.CONNECTION_TYPES + ("XX",)), _value, max_size=5)))
def test_connection_params_random_values(name, value):
    base = ConnectionParams()
    if name in ("C", "A", "U", "D", "F", "delay") and isinstance(value, dict):
        value = {**getattr(base, name), **value}
    try:
        c = ConnectionParams(**{name: value})
    except ValueError as e:
        assert _leading_name(str(e)).split("[")[0] == name, str(e)
        return
    got = getattr(c, name)
    vals = got.values() if isinstance(got, dict) else [got]
    assert all(type(v) is float and math.isfinite(v) for v in vals)


_SPEC_FIELDS = ["positions", "inhibitory", "pre", "post", "weight", "delay", "U", "D", "F", "i_offset", "v_reset",
                "stp", "v_reset_per_spike", "semantics", "delay_rule", "params", "meta"]


def _array_like(n: int, s: int):
    dtypes = st.sampled_from([np.float64, np.float32, np.int64, np.int32, np.uint8, bool, complex, object, "U3"])
    shapes = st.sampled_from([(s,), (n,), (n, 3), (0,), (s, 1), ()])
    fill = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 20), st.sampled_from([1e308, -1e308,
                                                                                                         0.5, 1, 0]))

    def build(dtype, shape, x):
        try:
            with np.errstate(all="ignore"):
                return np.full(shape, x).astype(dtype)
        except (ValueError, TypeError, OverflowError):
            return np.zeros(shape, dtype=dtype)

    return st.one_of(st.builds(build, dtypes, shapes, fill), _junk, st.lists(fill, max_size=4))


@SETTINGS
@given(st.data())
def test_liquid_spec_random_values(small, data):
    """Random replacements of one or two fields of a valid spec: a valid spec or a ValueError naming a field."""
    n, s = small.n, small.n_synapses
    names = data.draw(st.lists(st.sampled_from(_SPEC_FIELDS), min_size=1, max_size=2, unique=True))
    changes = {k: data.draw(_array_like(n, s)) for k in names}
    try:
        spec = small.replace(**changes)
    except ValueError as e:
        msg = str(e)
        assert _leading_name(msg).split("[")[0] in _SPEC_FIELDS + ["synapse"], msg
        return
    assert spec.positions.dtype == np.float64 and spec.pre.dtype == np.int64 and spec.inhibitory.dtype == bool
    for k in ("positions", "weight", "delay", "U", "D", "F"):
        assert np.isfinite(getattr(spec, k)).all()
    assert spec.n_synapses == 0 or (spec.pre.min() >= 0 and spec.post.max() < spec.n)
    assert isinstance(spec.stp, bool) and isinstance(spec.params, LIFParams)


@SETTINGS
@given(st.one_of(_value, st.none()), st.one_of(st.none(), st.sampled_from(["ok", "nan", "huge", "shape", "complex",
                                                                          "int"])),
       st.one_of(st.none(), st.sampled_from(["v_init", "i_offset", "v_reset"])), _number)
def test_trial_setup_random_values(small, sigma, noise, const_field, const_value):
    n = small.n
    noise_arr = {None: None, "ok": np.zeros((2, n)), "nan": np.full((2, n), np.nan), "huge": np.full((2, n), 1e200),
                 "shape": np.zeros((2, n + 1)), "complex": np.zeros((2, n), complex),
                 "int": np.ones((2, n), np.int64)}[noise]
    consts = None
    if const_field is not None:
        c = {"v_init": np.full(n, 14.0), "i_offset": np.full(n, 14.0), "v_reset": np.full(n, 14.0)}
        try:
            c[const_field] = np.full(n, const_value, dtype=np.float64)
        except (OverflowError, ValueError):
            c[const_field] = np.full(n, np.inf)
        consts = TrialConstants(**c)
    try:
        out = check_setup(TrialSetup(seed=3, noise_sigma=sigma, noise=noise_arr, constants=consts), small)
    except ValueError as e:
        assert str(e).startswith("setup."), str(e)
        assert _leading_name(str(e)).split(".")[1].split("[")[0] in ("noise_sigma", "noise", "constants"), str(e)
        return
    assert type(out.sigma) is float and 0 <= out.sigma <= P.NOISE_SIGMA_NA[1]
    assert out.noise is None or (out.noise.dtype == np.float64 and np.isfinite(out.noise).all())


@SETTINGS
@given(st.sampled_from(["coef", "intercept", "bias", "range_"]), _array_like(3, 4))
def test_readout_random_values(name, value):
    kw = {"coef": np.zeros((3, 4)), "intercept": np.zeros(3), "bias": np.zeros(3), "range_": np.ones(3)}
    kw[name] = value
    try:
        r = LinearReadout.from_arrays(kw["coef"], kw["intercept"], kw["bias"], kw["range_"])
    except ValueError as e:
        assert _leading_name(str(e)) in ("coef", "intercept", "bias", "range_"), str(e)
        return
    assert np.isfinite(r.coef_).all() and np.isfinite(r.intercept_).all()


def test_spec_file_with_bad_values_names_the_file_and_field(tmp_path, small):
    """A saved spec whose values were changed to NaN delays / a string dt is refused naming both."""
    import json

    p = small.save(tmp_path / "liq.npz")
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["delay"] = arrays["delay"].copy()
    arrays["delay"][0] = np.nan
    np.savez(tmp_path / "nan.npz", **arrays)
    with pytest.raises(ValueError, match=r"nan\.npz: not a valid LiquidSpec \(ValueError: delay contains NaN"):
        LiquidSpec.load(tmp_path / "nan.npz")
    header = json.loads(bytes(arrays["header"]).decode())
    header["params"]["dt"] = "2"
    header["params"]["colour"] = 1
    arrays = {k: v for k, v in arrays.items() if k != "delay"} | {"delay": small.delay,
                                                                   "header": np.frombuffer(json.dumps(header).encode(),
                                                                                           np.uint8)}
    np.savez(tmp_path / "dt.npz", **arrays)
    with pytest.raises(ValueError, match=r"dt\.npz: not a valid LiquidSpec \(TypeError: .*colour"):
        LiquidSpec.load(tmp_path / "dt.npz")
