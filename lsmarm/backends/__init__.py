"""Simulators of a :class:`~lsmarm.liquid.LiquidSpec` behind one protocol (:mod:`.protocol`).

``get(name)`` returns the backend class: ``"native"`` (the C++ kernel, default), ``"brian2"`` (the
readable reference), ``"spinnaker"`` (the fixed-point emulator of :mod:`spinnaker`).
"""

from __future__ import annotations

import importlib

from .protocol import (MODES, Backend, ClosedLoopResult, ClosedLoopTask, TrialResult, TrialSetup,
                       check_ensemble, check_mode)

BACKENDS = {
    "native": ("lsmarm.backends.native", "NativeBackend"),
    "brian2": ("lsmarm.backends.brian2", "Brian2Backend"),
    "spinnaker": ("spinnaker.emulator", "SpinnakerBackend"),
}


def get(name: str) -> type[Backend]:
    """The backend class called ``name``; raises ``ValueError`` for an unknown or unavailable one."""
    if name not in BACKENDS:
        raise ValueError(f"backend={name!r} is not allowed; choose one of {tuple(BACKENDS)}")
    module, cls = BACKENDS[name]
    try:
        return getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"backend {name!r} is not available: {e}") from e


__all__ = ["BACKENDS", "MODES", "Backend", "ClosedLoopResult", "ClosedLoopTask", "TrialResult",
           "TrialSetup", "check_ensemble", "check_mode", "get"]
