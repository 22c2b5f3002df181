import pytest

from lsmarm.params import ConnectionParams, LIFParams, check_semantics, delay_steps


def test_defaults_are_the_thesis():
    p = LIFParams()
    assert (p.tau_m, p.cm, p.tau_syn_E, p.tau_syn_I, p.v_thresh) == (30.0, 30.0, 3.0, 6.0, 15.0)
    assert p.v_reset == (13.8, 14.49) and p.i_offset == (13.5, 14.5) and p.v_init == (13.5, 14.9)
    c = ConnectionParams()
    assert c.lam == 1.2 and c.C["EE"] == 0.3 and c.A["IE"] == -47.0


@pytest.mark.parametrize("kw, words", [
    ({"tau_m": -1.0}, ["tau_m=-1.0", "(0"]),
    ({"cm": 0.0}, ["cm=0.0", "allowed"]),
    ({"v_thresh": -5.0}, ["v_thresh", "allowed"]),
    ({"i_noise": -0.1}, ["i_noise", "[0"]),
    ({"v_reset": (14.0, 13.0)}, ["v_reset", "low must be <= high"]),
    ({"v_reset": (13.0, 16.0)}, ["v_reset[1]", "allowed"]),
    ({"dt": float("nan")}, ["dt", "NaN"]),
])
def test_bad_lif_values_name_the_parameter(kw, words):
    with pytest.raises(ValueError) as e:
        LIFParams(**kw)
    for w in words:
        assert w in str(e.value)


def test_bad_connection_values():
    with pytest.raises(ValueError, match=r"C\[EE\]=1.5 is out of range"):
        ConnectionParams(C={"EE": 1.5, "EI": 0.2, "IE": 0.4, "II": 0.1})
    with pytest.raises(ValueError, match="lam"):
        ConnectionParams(lam=0)
    with pytest.raises(ValueError, match="keys"):
        ConnectionParams(A={"EE": 1.0})


def test_semantics_and_delays():
    with pytest.raises(ValueError, match="semantics='foo'"):
        check_semantics("foo")
    assert list(delay_steps([1.5, 0.8, 2.0, 4.1], 2.0)) == [0, 0, 1, 2]
    assert list(delay_steps([1.5, 0.8, 2.0, 4.1], 2.0, "round")) == [1, 0, 1, 2]
    with pytest.raises(ValueError, match="delay_rule"):
        delay_steps([1.0], 2.0, "floor")
