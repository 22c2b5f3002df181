"""Equivalence suite fixtures: the backends under test (``--backends``, default native,brian2),
runs cached for the session (a Brian2 network compiles once and is reused), and the numpy reference
steppers of :mod:`lsmarm.backends.reference`."""

from __future__ import annotations

import itertools

import pytest

from lsmarm import backends
from lsmarm import equivalence as eq

_RUNS: dict = {}


def selected_backends(config) -> list[str]:
    names = [b.strip() for b in str(config.getoption("--backends")).split(",") if b.strip()]
    if not names:
        raise pytest.UsageError("--backends must name at least one backend")
    return names


def pytest_generate_tests(metafunc):
    names = selected_backends(metafunc.config)
    if "backend" in metafunc.fixturenames:
        metafunc.parametrize("backend", names)
    if "backend_pair" in metafunc.fixturenames:
        pairs = list(itertools.combinations(names, 2))
        if pairs:
            metafunc.parametrize("backend_pair", pairs, ids=["-vs-".join(p) for p in pairs])
        else:
            metafunc.parametrize("backend_pair", [pytest.param(None, marks=pytest.mark.skip(
                reason="needs two backends in --backends"))], ids=["one-backend"])


def require(backend: str) -> None:
    """Fail when ``backend`` cannot be loaded: every backend the suite selects is a dependency of this
    project (Brian2 included), so a missing one is a broken install, not a reason to skip."""
    try:
        backends.get(backend)
    except ValueError as e:
        pytest.fail(f"backend {backend!r} is selected (--backends) but cannot be loaded: {e}")


def cached(key, fn):
    """Run ``fn()`` once per session per ``key``."""
    if key not in _RUNS:
        _RUNS[key] = fn()
    return _RUNS[key]


@pytest.fixture(scope="session")
def reference():
    """The numpy reference simulator's module."""
    import lsmarm.backends.reference as ref

    return ref
