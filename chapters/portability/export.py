"""``make export`` (``python -m chapters.portability.export``): the study's square controller (row d:
readouts trained on emulator spikes) as a SpiNNaker description (manifest, arrays, quantisation
report), two PyNN scripts (:mod:`spinnaker.pynn_export`): ``pynn_network.py`` replays one recorded
closed-loop trial of the emulator open loop (its inputs, one noise source per core with the trial's
recorded seeds: the emulator ran it on the chip's noise generator, so a board can be compared with it
spike for spike, ``recorded_spikes.npz``) and ``pynn_live.py`` runs the closed loop live with the host
process of :mod:`spinnaker.live`; and the network's resource table (:mod:`spinnaker.resources`)."""

from __future__ import annotations

import json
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
    from spinnaker.pynn_export import write_live_script, write_pynn_script
    from spinnaker.resources import resources, resources_markdown

    exp = result.experiment
    cfg = exp.config
    setup = exp.shapes["square"]
    ros = [r.pair() for r in result.readouts.values()]
    task = ClosedLoopTask(code=exp.code, readouts=ros, bias=setup.bias, range_=setup.span, start=setup.teacher[0],
                          steps=cfg.steps, mode="parallel")
    seeds = child_seeds(cfg.seed, len(setup.specs))
    res = backends.get("spinnaker").closed_loop(setup.specs, task, [TrialSetup(seed=s, noise_sigma=cfg.noise_sigma)
                                                                    for s in seeds], record_inputs=True,
                                                record_spikes=True, noise="chip", noise_sources="core")
    consts = [trial_constants(s, np.random.default_rng(x)) for s, x in zip(setup.specs, seeds)]
    folder = Path(folder)
    desc = export(setup.specs, exp.code, ros, setup.bias, setup.span, folder, constants=consts, start=setup.teacher[0],
                  mode="parallel", noise_sigma=cfg.noise_sigma,
                  meta={"controller": "chapter-5 square, parallel, readouts trained on emulator spikes",
                        "trial_seeds": seeds, "noise": "chip (mars_kiss64), one source per core",
                        "noise_seeds": res.extras["noise_seeds"]})
    inputs = [res.extras["inputs"][:, k] for k in range(len(setup.specs))]
    write_pynn_script(desc, folder, inputs, steps=cfg.steps, noise_seeds=res.extras["noise_seeds"])
    write_live_script(folder)
    np.save(folder / "recorded_command.npy", res.command)
    np.savez(folder / "recorded_spikes.npz", **{f"liquid{k}": s for k, s in enumerate(res.spikes)})
    table = resources(desc, res.spikes, inputs)
    (folder / "resources.json").write_text(json.dumps(table, indent=1) + "\n")
    (folder / "resources.md").write_text("# Resources of the exported network\n\n" + resources_markdown(table))
    return Outputs(lines=[f"description, report, PyNN scripts (pynn_network.py, pynn_live.py) and resources.md in "
                          f"{folder}/", f"cores {table['totals']['cores']}, largest share of the tick's cycle budget "
                          f"{100 * table['totals']['max_budget_fraction']:.1f} % (cost model in resources.md)"],
                   files=[folder])


EXPORT = Chapter(
    prog="python -m chapters.portability.export",
    description=__doc__, config=PortabilityConfig, presets={"study": STUDY},
    experiment=lambda config, author_data=None: RowExperiment("d", config, tests=False),
    outputs=export_outputs, folder=lambda config, preset, base=None: Path(base or "figures/spinnaker/export"))

if __name__ == "__main__":
    raise SystemExit(EXPORT.main())
