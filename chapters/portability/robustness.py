"""Does chapter 6's noise robustness and chapter 7's damage robustness survive fixed point? Those chapters'
key levels run on the float kernel (their thesis runs) and on the emulator, and are compared trial by
trial.

- Chapter 6 (:mod:`chapters.ch6`): Modular and Monolithic at A_noise 1.0, 1.5, 2.0
  (``Ch6Config(level_step=0.5, test_trials=30)``), once with ``backend="native"`` and once with ``backend="spinnaker"``
  (chapter 6 then trains its readouts on the emulator and tests on it).
- Chapter 7 (:mod:`chapters.ch7`): the intact systems and 1 and 2 whole columns removed
  (``Ch7Config(experiments=("columns",), columns_levels=(1, 2), test_trials=30)``), on ``"native"`` and on
  ``"spinnaker"`` (chapter 7 tests chapter 6's native-trained readouts on the emulator).

Both chapters derive their trial seeds from their own seed key and the condition, not the backend, so
trial k of a condition starts from the same seed, liquid seeds and per-trial constants on both
simulators. The noise is each backend's own draw (chapters 6 and 7 supply no noise arrays), and the
float rows run the ``bee`` semantics of the thesis while the emulator runs the chip's: the comparison
measures the semantics and the arithmetic together, and for chapter 6 the retraining as well.
"""

from __future__ import annotations

import numpy as np

from chapters.reporting import Row, claim_row, equivalence_row

CH6_LEVELS = (1.0, 1.5, 2.0)
CH7_COLUMNS = (1, 2)
BACKENDS = ("native", "spinnaker")
TRIALS = 30
"""Test trials per condition and system (the chapters run 100): the emulator's closed loop costs about
0.26 s of CPU per 2000-step trial of five liquids (1.5 s when its host loop stepped in Python), against
0.05 s natively."""


def chapter_configs(seed: int) -> dict:
    """{chapter: {backend: configuration}} of the rows."""
    from chapters.ch6.config import Ch6Config
    from chapters.ch7.config import Ch7Config

    c6 = Ch6Config(level_min=CH6_LEVELS[0], level_max=CH6_LEVELS[-1], level_step=0.5, test_trials=TRIALS, seed=seed)
    c7 = Ch7Config(experiments=("columns",), columns_levels=CH7_COLUMNS, test_trials=TRIALS, seed=seed)
    return {"ch6": {b: c6.replace(backend=b) for b in BACKENDS}, "ch7": {b: c7.replace(backend=b) for b in BACKENDS}}


def _ch6_float():
    """Chapter 6 at the study's levels on the float kernel with chapter 6's own readouts: loaded from chapter 6's
    result folder (or trained there, as chapter 6 trains them; the same seeds, so the same readouts as a
    training of this run's own), as chapter 7 gets them (:class:`chapters.ch7.experiment.ReadoutSource`)."""
    from chapters.ch6.experiment import Ch6Experiment
    from chapters.ch7.experiment import ReadoutSource, ch6_config

    class Ch6Float(Ch6Experiment):
        def prepare(self) -> None:
            super().prepare()
            self.source = ReadoutSource(ch6_config(self.config), self.author_data)
            self._given: dict = {}

        def given_readouts(self) -> dict:
            return dict(self._given)

        def run(self, out="results", workers=None, progress=True, repair=False):
            src = self.source.run(out, workers, progress, repair)
            src.store.close()
            self._given = dict(src.readouts)
            return super().run(out, workers, progress, repair)

    return Ch6Float


def run(seed: int, out, workers=None, progress: bool = True, author_data=None, **options) -> dict:
    """Run (or read) the four experiments; {chapter: {backend: RunResult}}. The emulator's chapter 6 trains its
    readouts on emulator spikes; the float one uses chapter 6's own (:func:`_ch6_float`)."""
    from chapters.ch6.experiment import Ch6Experiment
    from chapters.ch7.experiment import Ch7Experiment

    cls = {("ch6", "native"): _ch6_float(), ("ch6", "spinnaker"): Ch6Experiment}
    return {ch: {b: cls.get((ch, b), Ch7Experiment)(cfg, author_data).run(out, workers, progress, **options)
                 for b, cfg in cfgs.items()}
            for ch, cfgs in chapter_configs(seed).items()}


def _costs(result) -> dict:
    """{condition name: (system, level, (trials,) raw DTW in trial order)}."""
    out = {}
    for c, recs in result.tests.items():
        out[c.name] = (c.mode, c.level, np.array([float(recs[t]["dtw"]) for t in sorted(recs)]))
    return out


def analyse(parts: dict) -> dict:
    """Per chapter and condition the paired costs of the two backends."""
    return {ch: {"native": _costs(r["native"]), "spinnaker": _costs(r["spinnaker"])} for ch, r in parts.items()}


def rows(parts: dict, seed: int = 0) -> tuple[list[Row], str]:
    """The equivalence row of every condition (emulator against float) and the claims: the system with the
    lower mean cost is the same on both, the cost rises from the lowest to the highest noise level
    (chapter 6) and from intact to 2 columns removed (chapter 7) on the emulator as on the float kernel;
    and a Markdown table of the means."""
    from scipy import stats

    an = analyse(parts)
    out: list[Row] = []
    table = ["| chapter | condition | float mean DTW (m) | emulator mean DTW (m) | trials |", "|---|---|---|---|---|"]
    what = {"ch6": "noise (chapter 6)", "ch7": "damage (chapter 7)"}
    for ch, sides in an.items():
        nat, emu = sides["native"], sides["spinnaker"]
        for name in nat:
            if name not in emu:
                continue
            system, level, a = nat[name]
            b = emu[name][2]
            n = min(a.size, b.size)
            table.append(f"| {ch} | {name} | {a.mean():.2f} | {b.mean():.2f} | {n} |")
            out.append(equivalence_row(f"{what[ch]}: DTW emulator / float, {name}", a[:n], b[:n], 0.10, seed=seed,
                                       definition=f"trial k of {name} on both simulators from the same seed (own "
                                                  "noise draws; bee float vs the chip's semantics)"))
        # the systems' order at every level, on both simulators
        levels = sorted({v[1] for v in nat.values()})
        for lv in levels:
            means = {side: {v[0]: v[2].mean() for v in d.values() if v[1] == lv} for side, d in sides.items()}
            if all(len(m) == 2 for m in means.values()):
                best = {side: min(m, key=m.get) for side, m in means.items()}
                emu_l = {v[0]: v[2] for v in emu.values() if v[1] == lv}
                p = float(stats.mannwhitneyu(*emu_l.values()).pvalue)
                out.append(claim_row(f"{what[ch]}: the cheaper system at level {lv:g} is the same on the emulator",
                                     f"float: {best['native']}", f"emulator: {best['spinnaker']} (Mann-Whitney p = {p:.2g})",
                                     best["native"] == best["spinnaker"],
                                     "lower mean raw DTW of the level's trials, float kernel vs emulator"))
        # the cost rises with the level (noise or damage), per system, on both
        for system in sorted({v[0] for v in nat.values()}):
            ends = {}
            for side, d in sides.items():
                lv = sorted((v[1], v[2]) for v in d.values() if v[0] == system)
                ends[side] = (lv[0], lv[-1])
            (l0, x0), (l1, x1) = ends["spinnaker"]
            (_, y0), (_, y1) = ends["native"]
            p = float(stats.mannwhitneyu(x1, x0, alternative="greater").pvalue)
            holds = bool(x1.mean() > x0.mean() and p < 0.05) if y1.mean() > y0.mean() else bool(not p < 0.05)
            out.append(claim_row(
                f"{what[ch]}: {system}'s cost from level {l0:g} to {l1:g} moves on the emulator as on the float kernel",
                f"float: {y0.mean():.2f} -> {y1.mean():.2f} m", f"emulator: {x0.mean():.2f} -> {x1.mean():.2f} m",
                holds, "if the float cost rises, the emulator's rises too (mean, and Mann-Whitney p < 0.05 one-sided); "
                       "if it does not, the emulator shows no significant rise"))
    return out, "\n".join(table)
