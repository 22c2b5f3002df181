"""The chip's noise (mars_kiss64 + spinn_common's inverse-CDF Gaussian), the board's V-recording
convention and the host link (latency, packet loss) of the emulator's closed loop."""

import numpy as np
import pytest

from lsmarm import backends
from lsmarm.backends import ClosedLoopTask, TrialSetup
from lsmarm.encoding import baxter_code, normalise
from lsmarm.liquid import bee_liquid
from spinnaker import chip_noise as C
from spinnaker.emulator import noise_seeds, trial_noise

SQUARE0 = [8504, 6373, 6528, 9820, 4728]


@pytest.fixture(scope="module")
def spec():
    return bee_liquid(SQUARE0).replace(semantics="spinnaker")


def test_kiss_first_output_by_hand():
    # seed (x, y, z, c) = (1, 2, 3, 4), spinn_common src/random.c by hand:
    # x = 314527869 + 1234567 = 315762436; y: 2 ^ 64 = 66, 66 ^ 0 = 66, 66 ^ (66 << 22) = 276824130;
    # t = 4294584393 * 3 + 4 = 12883753183 -> c = 2, z = 4293818591; x + y + z mod 2^32 = 591437861
    assert int(C.kiss_sequential((1, 2, 3, 4), 1)[0]) == 591437861


@pytest.mark.parametrize("count,lane", [(1, 512), (1000, 64), (2049, 512), (777, 100)])
def test_kiss_lanes_equal_sequential(count, lane):
    seeds = [C.source_seed(11, k) for k in range(3)] + [(0xFFFFFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 698769068)]
    got = C.kiss_streams(seeds, count, lane)
    block = C.kiss_block(seeds, count)  # the kernel's loop
    for s, g, b in zip(seeds, got, block):
        assert np.array_equal(g, C.kiss_sequential(s, count)) and np.array_equal(b, g)
    assert np.array_equal(C.kiss_sequential(C.kiss_jump(seeds[0], 500), 5), C.kiss_sequential(seeds[0], 505)[500:])


def test_seed_validation_as_spynnaker():
    assert C.validate_seed((5, 0, 7, 698769068)) == (5, 13031301, 7, 1)
    assert C.validate_seed((5, 9, 7, 3)) == (5, 9, 7, 4)
    with pytest.raises(ValueError, match="seed"):
        C.validate_seed((1, 2, 3))
    s = C.source_seed(3, 1)
    assert s == C.source_seed(3, 1) != C.source_seed(3, 2) and 1 <= s[3] <= 698769068 and s[1] != 0


def test_norminv_table_is_the_normal_quantile():
    from scipy.stats import norm

    t = C.norminv_table()
    bits = np.arange(65536)
    x = np.where(bits >= 32768, bits - 65536, bits)  # p - 1/2 as a signed 16-bit value
    order = np.argsort(x)
    assert np.all(np.diff(t[order]) >= 0)  # monotone
    q = norm.ppf((x + 32768 + 0.5) / 65536)
    central = np.abs(x) < 32700
    assert np.abs(t[central] / 32768.0 - q[central]).max() < 3e-3
    # the extreme table (normal.c low_values): -7.0 at the bottom, 4.1696 at the top
    assert t[32768] == -229376 and t[32767] == 136628 and t[32767 - 30] == 108334
    assert C.norminv_rbits(0) == 0
    with pytest.raises(ValueError, match="x="):
        C.norminv_rbits(40000)


def test_population_currents_are_the_cores_side_by_side():
    """The kernel's chip noise of a population is core_currents' slices side by side, for any stdev and mean."""
    seeds = [C.source_seed(3, k) for k in range(3)]
    for mean, stdev in ((0, 32768), (7, 3 * 32768 + 5), (2 ** 31 - 9, 2 ** 31 - 1)):
        want = np.concatenate(C.core_currents(seeds, 300, [256, 256, 88], mean, stdev), axis=1)
        assert np.array_equal(C.population_currents(seeds, 300, [256, 256, 88], mean, stdev), want)


def test_core_currents_statistics():
    cur = C.core_currents([C.source_seed(1, 0)], 400, [256], 0, 32768)[0] / 32768.0
    assert cur.shape == (400, 256)
    assert abs(cur.mean()) < 0.02 and abs(cur.std() - 1.0) < 0.02


def test_chip_noise_in_the_emulator(spec):
    code = baxter_code()
    act = code.indices(np.tile([[0.1, -0.3, 0.5, 0.9]], (60, 1)))
    B = backends.get("spinnaker")
    b = B(spec, code, noise="chip")
    b.reset(TrialSetup(seed=7))
    r1 = b.run(act, record_v=True)
    assert b.noise_seeds() == noise_seeds(7, 3, "core")
    # the supplied array of the same noise gives the same bits
    b2 = B(spec, code)
    b2.reset(TrialSetup(seed=7, noise=trial_noise(7, 60, spec.n, spec.params.i_noise, "chip")))
    r2 = b2.run(act, record_v=True)
    assert np.array_equal(r1.spikes, r2.spikes) and np.array_equal(r1.v, r2.v)
    # step by step continues the cores' streams
    b.reset(TrialSetup(seed=7))
    steps = np.stack([b.step(a) for a in act[:30]])
    rest = b.run(act[30:]).spikes
    assert np.array_equal(np.vstack([steps, rest]), r1.spikes)
    # the PCG noise is not the chip's
    b3 = B(spec, code)
    b3.reset(TrialSetup(seed=7))
    assert not np.array_equal(b3.run(act).spikes, r1.spikes)


def test_one_source_for_the_population_repeats_across_cores():
    z = trial_noise(7, 3, 600, 1.0, "chip", "population")
    assert np.array_equal(z[:, :256], z[:, 256:512])  # two full cores: the same noise every tick
    assert np.array_equal(z[0, 512:], z[0, :88]) and not np.array_equal(z[1, 512:], z[1, :88])
    zc = trial_noise(7, 3, 600, 1.0, "chip", "core")
    assert not np.array_equal(zc[:, :256], zc[:, 256:512])
    with pytest.raises(ValueError, match="noise_sources"):
        trial_noise(7, 3, 600, 1.0, "pcg", "population")


def test_board_v_recording_convention(spec):
    code = baxter_code()
    act = code.indices(np.tile([[0.3, 0.3, -0.5, 0.0]], (40, 1)))
    z = trial_noise(3, 40, spec.n, 1.0)
    B = backends.get("spinnaker")
    after, before = B(spec, code), B(spec, code, v_recording="before")
    after.reset(TrialSetup(seed=3, noise=z))
    before.reset(TrialSetup(seed=3, noise=z))
    ra, rb = after.run(act, record_v=True), before.run(act, record_v=True)
    assert np.array_equal(ra.spikes, rb.spikes)
    assert np.array_equal(rb.v[1:], ra.v[:-1])
    from lsmarm.liquid import trial_constants

    v0 = trial_constants(spec, np.random.default_rng(3)).v_init
    assert np.allclose(rb.v[0], v0, atol=2 ** -15)


@pytest.mark.parametrize("opt,val", [("noise", "mars"), ("noise_sources", "chip"), ("v_recording", "during"),
                                     ("host_latency", -1), ("host_latency", 65), ("host_latency", 1.5),
                                     ("packet_loss", 1.0), ("packet_loss", -0.1)])
def test_options_refused_by_name(spec, opt, val):
    with pytest.raises(ValueError, match=opt):
        backends.get("spinnaker")(spec, baxter_code(), **{opt: val})


def _task(spec, steps=80):
    code = baxter_code()
    rng = np.random.default_rng(5)
    ro = [(rng.normal(0, 0.02, (4, spec.n)), np.full(4, 0.5))]
    bias, span = np.array([-0.5, -0.2, 0.1, 0.8]), np.array([0.6, 0.5, 0.7, 0.4])
    return ClosedLoopTask(code=code, readouts=ro, bias=bias, range_=span, start=bias + 0.5 * span, steps=steps,
                          mode="single")


@pytest.mark.parametrize("d", [0, 1, 3])
def test_host_latency_delays_the_inputs(spec, d):
    task = _task(spec)
    res = backends.get("spinnaker").closed_loop([spec], task, [TrialSetup(seed=4)], record_inputs=True,
                                                host_latency=d)
    want = task.code.indices(normalise(res.command[:-1], task.bias, task.range_))
    got = res.extras["inputs"][:, 0]
    k = np.arange(task.steps)
    assert np.array_equal(got, want[np.maximum(k - d, 0)])


def test_packet_loss(spec):
    task = _task(spec)
    B = backends.get("spinnaker")
    base = B.closed_loop([spec], task, [TrialSetup(seed=4)], record_inputs=True, record_spikes=True)
    zero = B.closed_loop([spec], task, [TrialSetup(seed=4)], record_inputs=True, packet_loss=0.0)
    assert np.array_equal(base.command, zero.command)
    a = B.closed_loop([spec], task, [TrialSetup(seed=4)], record_inputs=True, packet_loss=0.3)
    b = B.closed_loop([spec], task, [TrialSetup(seed=4)], record_inputs=True, packet_loss=0.3)
    assert np.array_equal(a.command, b.command)  # deterministic from the trial's seeds
    n_in, n_out = a.extras["lost"]
    sent = (task.code.indices(normalise(a.command[:-1], task.bias, task.range_)) >= 0).sum()
    assert 0.2 * sent < n_in < 0.4 * sent and n_out > 0
    assert (a.extras["inputs"] == -1).sum() >= n_in
    assert not np.array_equal(a.command, base.command)


def test_pcg_noise_from_the_kernel_is_numpys():
    """The kernel's PCG64 noise (numpy's ziggurat on the tables read from numpy) draws numpy's standard normals bit
    for bit (20 million draws over several seeds, so thousands through the wedge and tail paths), the currents
    equal the numpy path's for any mean and stdev (wraps included), and the generator ends where numpy's does."""
    from lsmarm import _kernel
    from spinnaker import emulator as E

    ki, wi, fi = E.zig_tables()
    m64 = (1 << 64) - 1
    for seed in range(4):
        g = E.noise_generator(seed)
        st = g.bit_generator.state["state"]
        s, inc = st["state"], st["inc"]
        got, hi, lo = _kernel.spin_normals(s >> 64, s & m64, inc >> 64, inc & m64, ki, wi, fi, 5_000_000)
        want = g.standard_normal(5_000_000)
        assert np.array_equal(got, want)
        assert ((int(hi) << 64) | int(lo)) == g.bit_generator.state["state"]["state"]
    for steps, n, mean, stdev in [(400, 600, 0, 32768), (333, 7, 5, 3 * 32768 + 17), (50, 300, -2 ** 31 + 5, 2 ** 31 - 1)]:
        a, b = E.noise_generator(9), E.noise_generator(9)
        for _ in range(2):  # the second call continues the stream
            assert np.array_equal(E.noise_currents(a, steps, n, mean, stdev), E.noise_currents_numpy(b, steps, n, mean, stdev))
            assert a.bit_generator.state == b.bit_generator.state
