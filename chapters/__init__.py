"""One package per thesis chapter: configuration (the thesis's tables), experiment, figures, report.

Chapters compose :mod:`lsmarm` pieces and talk to simulators only through :mod:`lsmarm.backends`.
"""
