"""``make export`` (``python -m chapters.portability.export``): the study's square controller (row d:
readouts trained on emulator spikes) as a SpiNNaker description (manifest, arrays, quantisation
report) and a PyNN script replaying one recorded trial (:mod:`spinnaker.export`,
:mod:`spinnaker.pynn_export`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lsmarm.experiment import Chapter, Outputs, RunResult, child_seeds

from .config import STUDY, PortabilityConfig
from .experiment import RowExperiment


def export_outputs(result: RunResult, folder: Path, figures: bool = True) -> Outputs:
    """Run one recorded closed-loop trial on the emulator and write the description and PyNN script."""
    from lsmarm import backends
    from lsmarm.backends import ClosedLoopTask, TrialSetup
    from lsmarm.liquid import trial_constants
    from spinnaker.export import export
    from spinnaker.pynn_export import write_pynn_script

    exp = result.experiment
    cfg = exp.config
    setup = exp.shapes["square"]
    ros = [r.pair() for r in result.readouts.values()]
    task = ClosedLoopTask(code=exp.code, readouts=ros, bias=setup.bias, range_=setup.span, start=setup.teacher[0],
                          steps=cfg.steps, mode="parallel")
    seeds = child_seeds(cfg.seed, len(setup.specs))
    res = backends.get("spinnaker").closed_loop(setup.specs, task, [TrialSetup(seed=s, noise_sigma=cfg.noise_sigma)
                                                                    for s in seeds], record_inputs=True)
    consts = [trial_constants(s, np.random.default_rng(x)) for s, x in zip(setup.specs, seeds)]
    folder = Path(folder)
    desc = export(setup.specs, exp.code, ros, setup.bias, setup.span, folder, constants=consts, start=setup.teacher[0],
                  mode="parallel", noise_sigma=cfg.noise_sigma,
                  meta={"controller": "chapter-5 square, parallel, readouts trained on emulator spikes",
                        "trial_seeds": seeds})
    inputs = res.extras["inputs"]
    write_pynn_script(desc, folder, [inputs[:, k] for k in range(len(setup.specs))], steps=cfg.steps)
    np.save(folder / "recorded_command.npy", res.command)
    return Outputs(lines=[f"description, report and PyNN script in {folder}/"], files=[folder])


EXPORT = Chapter(
    prog="python -m chapters.portability.export",
    description=__doc__, config=PortabilityConfig, presets={"study": STUDY},
    experiment=lambda config, author_data=None: RowExperiment("d", config, tests=False),
    outputs=export_outputs, folder=lambda config, preset, base=None: Path(base or "figures/spinnaker/export"))

if __name__ == "__main__":
    raise SystemExit(EXPORT.main())
