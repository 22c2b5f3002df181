"""PyNN export: the scripts' data reproduce the description; the marked test maps both scripts (the
recorded-trial replay and the live closed loop) with sPyNNaker on a virtual board.

The ``spinnaker``-marked test runs with ``LSMARM_SPYNNAKER_PYTHON`` pointing at an interpreter that has
sPyNNaker 7.4.1 (``make test`` creates one in .venv-spinnaker/ and sets it; the test then fails, never
skips, when that interpreter cannot run the scripts), or with sPyNNaker importable here; otherwise it
is skipped (``pytest -m spinnaker`` by hand).
"""

import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from lsmarm.encoding import baxter_code
from lsmarm.liquid import bee_liquid
from spinnaker.export import describe
from spinnaker.emulator import noise_seeds
from spinnaker.pynn_export import SPYNNAKER_CFG, network_arrays, write_live_script, write_pynn_script

SQUARE0 = [8504, 6373, 6528, 9820, 4728]


@pytest.fixture(scope="module")
def desc():
    return describe([bee_liquid(SQUARE0)], baxter_code())


def test_script_data_reproduce_description(desc, tmp_path):
    code = baxter_code()
    act = code.indices(np.tile([[0.1, -0.3, 0.5, 0.9]], (20, 1)))
    act[5, 2] = -1
    path = write_pynn_script(desc, tmp_path, [act])
    compile(path.read_text(), str(path), "exec")  # valid Python
    data = dict(np.load(tmp_path / "pynn_network.npz"))
    assert data["timestep_ms"] == 2.0 and data["run_ms"] == 40.0
    sp = desc.synapse_params("liquid0")
    for pr in desc.incoming("liquid0"):
        c = data[pr["name"]]
        assert c.shape == (pr["n_words"], 4)
        shift = sp["shifts"][pr["type"]]
        field = np.rint(c[:, 2] * 2.0 ** (15 - shift))  # what the host computes from the script's weights
        assert np.array_equal(field, desc.projection_synapses(pr)["weight_field"])
        assert np.all(c[:, 3] == 2.0)  # delay 1 tick = 2 ms
    # the input spike times: tick k -> k * 2 ms, silent groups send nothing
    start, times = data["input0.start"], data["input0.times"]
    u = int(act[0, 2])
    assert np.array_equal(times[start[u]:start[u + 1]], [2.0 * k for k in range(20) if k != 5])
    # parameters decode the s16.15 bits exactly
    assert np.array_equal(data["liquid0.v_thresh"], np.full(600, 15.0))
    assert data["liquid0.noise_stdev"] == 1.0
    # one noise source per core's slice, with recorded seeds (default: the emulator's for trial seed 0)
    assert data["liquid0.core_slices"].tolist() == [[0, 256], [256, 512], [512, 600]]
    assert [tuple(s) for s in data["liquid0.noise_seeds"].tolist()] == noise_seeds(0, 3, "core")
    seeds = json.loads((tmp_path / "noise_seeds.json").read_text())["liquid0"]["seeds"]
    assert seeds == data["liquid0.noise_seeds"].tolist() and len({tuple(x) for x in seeds}) == 3
    mine = [[(1, 2, 3, 4)] * 3]
    assert network_arrays(desc, [act], noise_seeds=mine)["liquid0.noise_seeds"].tolist() == [[1, 2, 3, 4]] * 3
    live = write_live_script(tmp_path)
    compile(live.read_text(), str(live), "exec")
    assert "SpikeInjector" in (tmp_path / "pynn_network.py").read_text()


def test_network_arrays_checks_inputs(desc):
    with pytest.raises(ValueError, match="one"):
        network_arrays(desc, [None, None])
    with pytest.raises(ValueError, match="noise_seeds"):
        network_arrays(desc, None, noise_seeds=[[(1, 2, 3)]])


def _spynnaker_python():
    env = os.environ.get("LSMARM_SPYNNAKER_PYTHON")
    if env:  # set (make test): it must work
        r = subprocess.run([env, "-c", "import spynnaker, pyNN.spiNNaker"], capture_output=True, text=True)
        assert r.returncode == 0, f"LSMARM_SPYNNAKER_PYTHON={env} cannot import sPyNNaker: {r.stderr[-2000:]}"
        return env
    if importlib.util.find_spec("spynnaker") is not None:
        return sys.executable
    pytest.skip("sPyNNaker is not installed (optional extra 'spinnaker'; or set LSMARM_SPYNNAKER_PYTHON)")


@pytest.mark.spinnaker
def test_spynnaker_virtual_board_maps_and_chooses_our_shifts(desc, tmp_path):
    """sPyNNaker maps the script's network and generates its data on a virtual board (no hardware);
    with our max_expected_summed_weight it picks our shifts; its own rule is recorded beside them."""
    py = _spynnaker_python()
    home = tmp_path / "home"
    home.mkdir()
    (home / ".spynnaker.cfg").write_text(SPYNNAKER_CFG)
    code = baxter_code()
    path = write_pynn_script(desc, tmp_path / "net", [code.indices(np.zeros((50, 4)))])
    env = dict(os.environ, HOME=str(home))
    got = {}
    for flag in ([], ["--no-override"]):
        out = tmp_path / f"spikes{len(flag)}.npz"
        r = subprocess.run([py, str(path), "--out", str(out)] + flag, cwd=path.parent, env=env, capture_output=True,
                           text=True, timeout=1200)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        got[bool(flag)] = json.loads((out.with_name("shifts.json")).read_text())["liquid0"]
    ours = desc.synapse_params("liquid0")["shifts"]
    assert got[False] == ours
    assert got[True] is not None and all(s >= o for s, o in zip(got[True], ours))  # its own rule is no tighter
    # the live closed-loop script maps too: SpikeInjector inputs, live output, per-core noise sources
    live = write_live_script(path.parent)
    r = subprocess.run([py, str(live), "--map-only"], cwd=path.parent, env=env, capture_output=True, text=True,
                       timeout=1200)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert json.loads(r.stdout.strip().splitlines()[-1]) == {"mapped": ["liquid0"]}
