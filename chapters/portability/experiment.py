"""The portability study (``make spinnaker``): the chapter-5 square on the SpiNNaker emulator.

For the chapter-5 square with its five liquids, ``test_trials`` parallel closed-loop trials of:

(a) native float kernel, ``bee`` semantics, readouts trained on it (the thesis);
(b) native float kernel, ``spinnaker`` semantics (sPyNNaker's tick in float64), readouts retrained on it;
(c) the emulator (fixed point, chip arithmetic) with (b)'s readouts;
(d) the emulator with readouts retrained on emulator spikes.

(a) -> (b) measures the semantics (Euler vs exponential, the threshold delay, the clamp, ...), (b) -> (c)
the quantisation alone, (d) what retraining on the chip recovers. Each row is chapter 5's experiment
(:class:`chapters.ch5.experiment.Ch5Experiment`: teacher, training rows, Ridge, seeds) with its own
semantics, backend and result store (resumable); its seeds derive from the row's store name.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from chapters.ch5.config import Ch5Config
from chapters.ch5.experiment import Ch5Experiment
from lsmarm.experiment import Condition, Experiment, RunResult
from lsmarm.results import experiment_name

from .config import PortabilityConfig

ROWS = {
    "a": {"backend": "native", "semantics": "bee", "train": True,
          "label": "(a) native float, bee semantics (thesis)"},
    "b": {"backend": "native", "semantics": "spinnaker", "train": True,
          "label": "(b) native float, spinnaker semantics, retrained"},
    "c": {"backend": "spinnaker", "semantics": "spinnaker", "train": False, "readouts_of": "b",
          "label": "(c) emulator, (b)'s readouts"},
    "d": {"backend": "spinnaker", "semantics": "spinnaker", "train": True,
          "label": "(d) emulator, retrained on emulator spikes"},
}
GOAL = 0.10


def row_config(row: str, config: PortabilityConfig) -> Ch5Config:
    """Chapter 5's configuration of one row: the square, its counts, the row's backend."""
    return Ch5Config(shapes=("square",), train_trials=config.train_trials, test_trials=config.test_trials,
                     large_trials=0, steps=2000, backend=ROWS[row]["backend"], seed=config.seed)


class RowExperiment(Ch5Experiment):
    """One row of the study: chapter 5's square in parallel mode with the row's semantics and backend.

    given: readouts of another row (row c runs row b's); tests=False trains only (the export)."""

    seed_key = None
    modes = ("parallel",)

    def __init__(self, row: str, config: PortabilityConfig, given: dict | None = None, tests: bool = True):
        self.row, self.study, self._given, self._tests = row, config, given, tests
        self.desc = f"study ({row})"
        super().__init__(row_config(row, config))

    def prepare(self) -> None:
        super().prepare()
        sem = ROWS[self.row]["semantics"]
        self.shapes = {k: dataclasses.replace(v, specs=[s.replace(semantics=sem) for s in v.specs])
                       for k, v in self.shapes.items()}

    def store_config(self) -> dict:
        # the row's seeds derive from its store's name, a hash of this: large_trials (always 0 here) is left
        # out so that the rows keep the seeds they had before chapter 5 gained its large runs
        cfg = {k: v for k, v in self.config.to_dict().items() if k != "large_trials"}
        return {**cfg, "row": self.row}

    def store_name(self) -> str:
        return experiment_name(f"spinnaker-study-{self.row}{'-quick' if self.study.quick else ''}", self.store_config())

    def training_conditions(self) -> list[Condition]:
        return [] if self._given is not None else super().training_conditions()

    def given_readouts(self) -> dict:
        return dict(self._given or {})

    def test_conditions(self) -> list[Condition]:
        return super().test_conditions() if self._tests else []

    def record(self, condition: Condition, trial: int, result) -> dict:
        out = super().record(condition, trial, result)
        counters = result.extras.get("counters")
        if counters is not None:
            for k in ("saturations", "wraps", "spikes"):
                out[k] = np.stack([c[k] for c in counters])
        return out


class Study(Experiment):
    """The four rows, run in order (row c needs row b's readouts); the result's ``parts`` holds each
    row's :class:`RunResult`."""

    desc = "study"

    def run(self, out: str | Path = "results", workers: int | None = None, progress: bool = True,
            **options) -> RunResult:
        t0 = time.perf_counter()
        parts: dict[str, RunResult] = {}
        for row, r in ROWS.items():
            given = None if r["train"] else parts[r["readouts_of"]].readouts
            parts[row] = RowExperiment(row, self.config, given).run(out, workers, progress, **options)
        last = parts["d"]
        setup = last.experiment.shapes["square"]
        membrane = membrane_error(setup, self.config.seed)
        return RunResult(self.config, last.store, self, {}, {}, time.perf_counter() - t0, parts=parts,
                         extras={"membrane": membrane})


def membrane_error(setup, seed: int = 0, steps: int = 1000) -> dict:
    """Largest |v_c - v_b| (mV) of liquid 0 over one teacher-forced trial with identical inputs, supplied
    noise and constants: (b) the float ``spinnaker`` semantics, (c) the emulator. Also the tick of the
    first spike-raster difference and the error before it."""
    from lsmarm import backends
    from lsmarm.backends import TrialSetup
    from lsmarm.encoding import baxter_code, normalise
    from lsmarm.liquid import trial_constants

    spec = setup.specs[0].replace(semantics="spinnaker")
    code = baxter_code()
    act = code.indices(normalise(setup.teacher[:steps], setup.bias, setup.span))
    rng = np.random.default_rng([seed, 77])
    st = TrialSetup(seed=seed, noise=rng.normal(0.0, 1.0, (act.shape[0], spec.n)),
                    constants=trial_constants(spec, np.random.default_rng(seed)))
    nb = backends.get("native")(spec, code, semantics="spinnaker")
    nb.reset(st)
    rb = nb.run(act, record_v=True)
    eb = backends.get("spinnaker")(spec, code)
    eb.reset(st)
    rc = eb.run(act, record_v=True)
    err = np.abs(rb.v - rc.v).max(axis=1)
    diff = (rb.spikes != rc.spikes).any(axis=1)
    first = int(np.argmax(diff)) if diff.any() else None
    return {"max_abs_mV": float(err.max()), "first_spike_difference_tick": first,
            "max_abs_mV_before_first_difference": float(err[:first].max()) if first else float(err.max()),
            "error_first_ticks_mV": err[:10].tolist(), "spike_agreement": float((rb.spikes == rc.spikes).mean()),
            "rate_b_Hz": float(rb.spikes.mean() / (spec.params.dt / 1000)),
            "rate_c_Hz": float(rc.spikes.mean() / (spec.params.dt / 1000)), "counters": eb.counters()}


