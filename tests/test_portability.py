"""The portability study (chapters.portability): the emulator against the float model, the study's
results against those written before it moved onto the experiment layer, and its command line."""

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from chapters.portability import CHAPTER
from chapters.portability.config import PortabilityConfig
from chapters.portability.experiment import ROWS, RowExperiment, membrane_error
from lsmarm.encoding import baxter_code, normalisation
from lsmarm.liquid import bee_liquid

from .helpers.digests import blas_signature, digests

BASELINE = json.loads((Path(__file__).parent / "data" / "regression_baseline.json").read_text())


def test_emulator_tracks_float_spinnaker_semantics():
    """Same inputs, noise and constants: the emulator (c) follows the native float 'spinnaker' semantics
    (b) to quantisation error until the first spike difference, and their rates agree."""
    specs = [bee_liquid([8504, 6373, 6528, 9820, 4728])]
    t = np.arange(1000) * 0.002
    theta = np.stack([0.3 * np.sin(2 * np.pi * t / 2 + p) for p in range(4)], 1)
    bias, span = normalisation(theta)
    m = membrane_error(SimpleNamespace(specs=specs, teacher=theta, bias=bias, span=span), seed=2, steps=300)
    # measured with this code: first difference at tick 106, 0.0181 mV before it, 99.962 % of the raster
    # equal, rates 87.028 / 87.022 Hz; the bounds keep a margin of about one quantum of each
    assert m["first_spike_difference_tick"] is None or m["first_spike_difference_tick"] >= 90
    assert m["max_abs_mV_before_first_difference"] < 0.03
    assert abs(m["rate_b_Hz"] - m["rate_c_Hz"]) < 0.002 * m["rate_b_Hz"]
    assert m["spike_agreement"] > 0.999
    assert baxter_code().n_groups == 4


def test_rows_are_chapter5_experiments_with_the_rows_semantics():
    cfg = PortabilityConfig(quick=True)
    row = RowExperiment("b", cfg)
    assert row.config.train_trials == 10 and row.config.test_trials == 4
    assert {s.semantics for s in row.shapes["square"].specs} == {ROWS["b"]["semantics"]}
    assert row.store_name().startswith("spinnaker-study-b-quick-")
    assert [c.name for c in row.test_conditions()] == ["square-parallel"]
    assert RowExperiment("d", cfg, tests=False).test_conditions() == []


def test_quick_study_gives_the_results_written_before_the_experiment_layer(tmp_path, capsys):
    """``python -m chapters.portability --quick`` stores, trial for trial and bit for bit, what
    ``python -m spinnaker.study --quick`` stored before the study moved onto the experiment layer
    (tests/data/regression_baseline.json; rows b-d train readouts with BLAS, so their bits are only
    comparable on the BLAS kernel that wrote the baseline)."""
    if blas_signature() != BASELINE["blas"]:
        pytest.skip(f"the baseline's readouts were fitted by BLAS {BASELINE['blas']}, this machine has "
                    f"{blas_signature()}: their last bits cannot be compared here")
    assert CHAPTER.main(["--quick", "--out", str(tmp_path / "r"), "--figures", str(tmp_path / "f"), "--workers", "1",
                         "--quiet"]) == 0
    assert "(c) vs (b):" in capsys.readouterr().out
    got = digests(tmp_path / "r")
    assert got.keys() == BASELINE["study_quick"].keys()
    assert got == BASELINE["study_quick"]
    report = json.loads((tmp_path / "f" / "report.json").read_text())
    assert set(report["dtw"]) == set(ROWS) and report["quick"] is True
