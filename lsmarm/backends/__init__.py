"""Simulators of a :class:`~lsmarm.liquid.LiquidSpec` behind one protocol (:mod:`.protocol`).

``get(name)`` returns a backend class from the registry. The registry is filled from the
``lsmarm.backends`` entry-point group (declared in a distribution's metadata, the way Brian2 devices
and pytest plugins register): this package declares ``native`` (the C++ kernel, the default),
``brian2`` (the readable reference) and ``reference`` (the numpy reference simulator); the
``spinnaker`` package declares its fixed-point emulator, so this library never names it.
:func:`register` adds one at run time (e.g. a backend under development).
"""

from __future__ import annotations

import importlib
from importlib import metadata

from .protocol import (MODES, Backend, CheckedSetup, CheckedTask, ClosedLoopResult, ClosedLoopTask, FeedbackMap,
                       InputMap, JointPositionPlant, Plant, TrialResult, TrialSetup, check_ensemble, check_mode,
                       check_seed, check_setup)

ENTRY_POINT_GROUP = "lsmarm.backends"
_REGISTRY: dict[str, str] = {}
_LOADED = False


def register(name: str, target: str) -> None:
    """Register the backend ``name`` as ``"module:Class"`` (loaded when first asked for)."""
    if not isinstance(name, str) or not name or not isinstance(target, str) or ":" not in target:
        raise ValueError(f"register needs a name and a 'module:Class' target, got {name!r}, {target!r}")
    _REGISTRY[name] = target


def _load_entry_points() -> None:
    global _LOADED
    if _LOADED:
        return
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        _REGISTRY.setdefault(ep.name, ep.value)
    _LOADED = True


def names() -> tuple[str, ...]:
    """The registered backend names."""
    _load_entry_points()
    return tuple(sorted(_REGISTRY))


def get(name: str) -> type[Backend]:
    """The backend class called ``name``; raises ``ValueError`` for an unknown or unavailable one."""
    _load_entry_points()
    if name not in _REGISTRY:
        raise ValueError(f"backend={name!r} is not allowed; choose one of {names()}")
    module, _, cls = _REGISTRY[name].partition(":")
    try:
        return getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"backend {name!r} is not available: {e}") from e


__all__ = ["ENTRY_POINT_GROUP", "MODES", "Backend", "CheckedSetup", "CheckedTask", "ClosedLoopResult",
           "ClosedLoopTask", "FeedbackMap", "InputMap", "JointPositionPlant", "Plant", "TrialResult", "TrialSetup",
           "check_ensemble", "check_mode", "check_seed", "check_setup", "get", "names", "register"]
