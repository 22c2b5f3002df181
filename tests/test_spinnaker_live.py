"""The host side of the live closed loop (spinnaker.live) against the emulator standing in for the board,
behind the same connection interface, with injected latency and dropped packets."""

import numpy as np
import pytest

from lsmarm import backends
from lsmarm.backends import ClosedLoopTask, TrialSetup
from lsmarm.encoding import baxter_code
from lsmarm.liquid import bee_liquid
from spinnaker.export import export
from spinnaker.live import EmulatedBoard, HostProcess, task_from_description

SQUARE0 = [8504, 6373, 6528, 9820, 4728]


@pytest.fixture(scope="module")
def setup():
    spec = bee_liquid(SQUARE0).replace(semantics="spinnaker")
    code = baxter_code()
    rng = np.random.default_rng(5)
    specs = [spec, spec]
    ro = [(rng.normal(0, 0.02, (4, spec.n)), np.full(4, 0.5)) for _ in specs]
    bias, span = np.array([-0.5, -0.2, 0.1, 0.8]), np.array([0.6, 0.5, 0.7, 0.4])
    task = ClosedLoopTask(code=code, readouts=ro, bias=bias, range_=span, start=bias + 0.5 * span, steps=60,
                          mode="parallel")
    return specs, code, task


def _setups():
    return [TrialSetup(seed=4), TrialSetup(seed=5)]


@pytest.mark.parametrize("d", [0, 2])
def test_host_process_on_the_emulated_board_is_the_emulators_closed_loop(setup, d):
    specs, code, task = setup
    ref = backends.get("spinnaker").closed_loop(specs, task, _setups(), record_inputs=True, host_latency=d)
    got = HostProcess(task, [s.n for s in specs]).run(EmulatedBoard(specs, code, _setups(), latency=d))
    assert np.array_equal(got["command"], ref.command)
    # what the host sent at tick k is what the board injected at tick k + d (the start's input before)
    k = np.arange(task.steps)
    assert np.array_equal(ref.extras["inputs"], got["inputs"][np.maximum(k - d, 0)])


def test_latency_changes_the_trajectory(setup):
    specs, code, task = setup
    a = HostProcess(task, [600, 600]).run(EmulatedBoard(specs, code, _setups(), latency=0))
    b = HostProcess(task, [600, 600]).run(EmulatedBoard(specs, code, _setups(), latency=3))
    assert not np.array_equal(a["command"], b["command"])


def test_dropped_packets(setup):
    specs, code, task = setup
    board = EmulatedBoard(specs, code, _setups(), loss=0.2)
    got = HostProcess(task, [600, 600]).run(board)
    sent = int((got["inputs"] >= 0).sum())
    n_in, n_out = board.lost
    assert 0.1 * sent < n_in < 0.3 * sent
    heard = int(got["spikes_heard"].sum())
    assert 0.1 < n_out / (n_out + heard) < 0.3  # about a fifth of the liquids' spikes never reach the host
    again = HostProcess(task, [600, 600]).run(EmulatedBoard(specs, code, _setups(), loss=0.2))
    assert np.array_equal(again["command"], got["command"])  # losses are drawn from the trial's seeds
    clean = HostProcess(task, [600, 600]).run(EmulatedBoard(specs, code, _setups()))
    assert not np.array_equal(clean["command"], got["command"])


def test_board_refuses_bad_links(setup):
    specs, code, _ = setup
    for kw, name in (({"latency": -1}, "latency"), ({"latency": 1.5}, "latency"), ({"loss": 1.0}, "loss")):
        with pytest.raises(ValueError, match=name):
            EmulatedBoard(specs, code, _setups(), **kw)
    board = EmulatedBoard(specs, code, _setups())
    with pytest.raises(ValueError, match="liquid"):
        board.send(2, np.array([1]))


def test_task_from_an_exported_description(setup, tmp_path):
    specs, code, task = setup
    desc = export(specs, code, task.readouts, task.bias, task.range_, tmp_path, start=task.start, mode="parallel")
    t2, sizes = task_from_description(desc, task.steps)
    assert sizes == [600, 600] and t2.mode == "parallel"
    a = HostProcess(task, sizes).run(EmulatedBoard(specs, code, _setups()))
    b = HostProcess(t2, sizes).run(EmulatedBoard(specs, code, _setups()))
    assert np.array_equal(a["command"], b["command"])
