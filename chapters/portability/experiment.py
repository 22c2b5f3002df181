"""The portability study (``make spinnaker``): chapter 5's square on SpiNNaker's fixed-point arithmetic,
in paired rows.

For the chapter-5 square with its five liquids, ``test_trials`` parallel closed-loop trials of each row:

(a) native float kernel, ``bee`` semantics, readouts trained on it (the thesis);
(b) native float kernel, ``spinnaker`` semantics (sPyNNaker's tick in float64), readouts retrained on it;
(c) the emulator (fixed point, chip arithmetic) with (b)'s readouts;
(d) the emulator with readouts retrained on emulator spikes;
(b-chip), (c-chip): (b) and (c) on the chip's own noise (mars_kiss64 + spinn_common's Gaussian), one
    noise source per core's slice; (b-pop), (c-pop): the same with one source for the population
    (every core starts from the same seed);
(c-lat1) ... (c-lat5): (c) with a host latency of d = 1 ... 5 ticks; (c-loss): (c) with packet loss.

**Paired rows.** Every row's trial seeds derive from the study's one seed key (``spinnaker-study``),
not from the row's store, so trial k of every row starts from the same seed: the same per-liquid
seeds, hence the same per-trial constants (v_init, i_offset, v_reset drawn from the liquid's seed),
and the same noise, which is computed once per trial from the liquid seeds
(:func:`spinnaker.emulator.trial_noise`: the emulator's PCG64 noise, or the chip's generator) and
supplied to both the float model and the emulator as the same array (its s16.15 values decoded, so
the emulator gets the very same bits). The pairs (b, c), (b-chip, c-chip), (b-pop, c-pop) therefore
differ in the arithmetic only; the condition rows differ from (c) in their one condition.

Each row is chapter 5's experiment (:class:`chapters.ch5.experiment.Ch5Experiment`: teacher, training
rows, Ridge) with its own semantics, backend and result store (resumable).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from chapters.ch5.config import Ch5Config
from chapters.ch5.experiment import Ch5Experiment
from lsmarm.experiment import Condition, Ensemble, Experiment, RunResult, child_seeds
from lsmarm.results import experiment_name

from .config import PortabilityConfig

_NATIVE = {"backend": "native", "semantics": "spinnaker"}
_EMU = {"backend": "spinnaker", "semantics": "spinnaker"}
ROWS = {
    "a": {"backend": "native", "semantics": "bee", "train": True, "label": "(a) native float, bee semantics (thesis)"},
    "b": {**_NATIVE, "train": True, "label": "(b) native float, spinnaker semantics, retrained"},
    "c": {**_EMU, "readouts_of": "b", "label": "(c) emulator, (b)'s readouts"},
    "d": {**_EMU, "train": True, "label": "(d) emulator, retrained on emulator spikes"},
    "b-chip": {**_NATIVE, "readouts_of": "b", "noise": "chip", "label": "(b-chip) float, chip noise per core"},
    "c-chip": {**_EMU, "readouts_of": "b", "noise": "chip", "label": "(c-chip) emulator, chip noise per core"},
    "b-pop": {**_NATIVE, "readouts_of": "b", "noise": "chip", "sources": "population",
              "label": "(b-pop) float, chip noise, one source per population"},
    "c-pop": {**_EMU, "readouts_of": "b", "noise": "chip", "sources": "population",
              "label": "(c-pop) emulator, chip noise, one source per population"},
    **{f"c-lat{d}": {**_EMU, "readouts_of": "b", "latency": d, "label": f"(c-lat{d}) emulator, host latency {d} ticks"}
       for d in range(1, 6)},
    "c-loss": {**_EMU, "readouts_of": "b", "loss": True, "label": "(c-loss) emulator, packet loss"},
}
GOAL = 0.10
SEED_KEY = "spinnaker-study"
PAIRS = (("b", "c", "the arithmetic (PCG64 noise)"), ("b-chip", "c-chip", "the arithmetic (chip noise, per core)"),
         ("b-pop", "c-pop", "the arithmetic (chip noise, one source)"))
"""The float / fixed-point pairs: the same trials, the arithmetic alone differs."""
CONDITIONS = (("c", "c-chip", "the chip's noise generator"), ("c-chip", "c-pop", "one noise source per population"),
              *((("c", f"c-lat{d}", f"host latency {d} ticks")) for d in range(1, 6)),
              ("c", "c-loss", "packet loss"), ("a", "b", "the semantics (bee -> spinnaker)"),
              ("c", "d", "retraining on emulator spikes"))
"""The condition pairs: (reference row, row, what differs)."""


def row_config(row: str, config: PortabilityConfig) -> Ch5Config:
    """Chapter 5's configuration of one row: the square, its counts, the row's backend."""
    return Ch5Config(shapes=("square",), train_trials=config.train_trials, test_trials=config.test_trials,
                     large_trials=0, steps=2000, backend=ROWS[row]["backend"], seed=config.seed)


class RowExperiment(Ch5Experiment):
    """One row of the study: chapter 5's square in parallel mode with the row's semantics, backend, noise
    and host link; seeds from the study's seed key (paired rows).

    given: readouts of another row (rows using ``readouts_of``); tests=False trains only (the export)."""

    seed_key = SEED_KEY
    modes = ("parallel",)

    def __init__(self, row: str, config: PortabilityConfig, given: dict | None = None, tests: bool = True):
        if row not in ROWS:
            raise ValueError(f"row={row!r} is not allowed; choose one of {tuple(ROWS)}")
        self.row, self.study, self._given, self._tests = row, config, given, tests
        self.desc = f"study ({row})"
        super().__init__(row_config(row, config))

    def prepare(self) -> None:
        super().prepare()
        sem = ROWS[self.row]["semantics"]
        self.shapes = {k: dataclasses.replace(v, specs=[s.replace(semantics=sem) for s in v.specs])
                       for k, v in self.shapes.items()}

    def store_config(self) -> dict:
        cfg = {k: v for k, v in self.config.to_dict().items() if k != "large_trials"}
        return {**cfg, "row": self.row, "options": self.options(), "noise": self.noise_kind(),
                "seed_key": SEED_KEY}

    def store_name(self) -> str:
        return experiment_name(f"spinnaker-study-{self.row}{'-quick' if self.study.quick else ''}", self.store_config())

    def noise_kind(self) -> tuple[str, str]:
        r = ROWS[self.row]
        return r.get("noise", "pcg"), r.get("sources", "core")

    def options(self) -> dict:
        """The emulator's host-link options of this row."""
        r = ROWS[self.row]
        if r["backend"] != "spinnaker":
            return {}
        return {"host_latency": int(r.get("latency", 0)),
                "packet_loss": float(self.study.packet_loss if r.get("loss") else 0.0)}

    def training_conditions(self) -> list[Condition]:
        return [] if self._given is not None else super().training_conditions()

    def given_readouts(self) -> dict:
        return dict(self._given or {})

    def test_conditions(self) -> list[Condition]:
        return super().test_conditions() if self._tests else []

    def ensemble(self, condition: Condition, trial: int, seed: int) -> Ensemble:
        """Chapter 5's trial with the row's noise supplied as arrays (the same for every row of a kind)."""
        from spinnaker.emulator import trial_noise

        ens = super().ensemble(condition, trial, seed)
        kind, sources = self.noise_kind()
        steps = int(ens.task.steps)
        ens.noise = [trial_noise(s, steps, spec.n, spec.params.i_noise if ens.noise_sigma is None else ens.noise_sigma,
                                 kind, sources) for s, spec in zip(child_seeds(seed, len(ens.specs)), ens.specs)]
        ens.options = self.options()
        return ens

    def record(self, condition: Condition, trial: int, result) -> dict:
        out = super().record(condition, trial, result)
        counters = result.extras.get("counters")
        if counters is not None:
            for k in ("saturations", "wraps", "spikes"):
                out[k] = np.stack([c[k] for c in counters])
        if "lost" in result.extras:
            out["lost"] = np.asarray(result.extras["lost"], dtype=np.int64)
        return out


class Study(Experiment):
    """The configured rows, run in order (a row using another's readouts runs after it); the result's
    ``parts`` holds each row's :class:`RunResult`."""

    desc = "study"

    def run(self, out: str | Path = "results", workers: int | None = None, progress: bool = True,
            **options) -> RunResult:
        t0 = time.perf_counter()
        parts: dict[str, RunResult] = {}
        for row in [r for r in ROWS if r in self.config.rows]:
            src = ROWS[row].get("readouts_of")
            given = None if src is None else parts[src].readouts
            parts[row] = RowExperiment(row, self.config, given).run(out, workers, progress, **options)
        last = next(iter(parts.values()))
        setup = last.experiment.shapes["square"]
        extras = {"membrane": membrane_error(setup, self.config.seed)}
        if self.config.robustness and not self.config.quick:
            from . import robustness

            extras["robustness"] = robustness.run(self.config.seed, out, workers, progress, self.author_data, **options)
        return RunResult(self.config, last.store, self, {}, {}, time.perf_counter() - t0, parts=parts, extras=extras)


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


