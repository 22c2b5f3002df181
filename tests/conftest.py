"""Shared fixtures: liquids are slow to build (the chapter-3 one takes seconds), so build once."""

import os
from pathlib import Path

import numpy as np
import pytest

TRIANGLE_LIQUID0 = [1604, 4865, 5606, 394, 3298]


def pytest_addoption(parser):
    """``--backends``: comma-separated backends for tests/equivalence (default native,brian2; env
    LSMARM_BACKENDS)."""
    parser.addoption("--backends", default=os.environ.get("LSMARM_BACKENDS", "native,brian2"),
                     help="comma-separated backends the equivalence suite runs (default: native,brian2)")


@pytest.fixture(scope="session")
def bee_spec():
    from lsmarm.liquid import bee_liquid

    return bee_liquid(TRIANGLE_LIQUID0)


@pytest.fixture(scope="session")
def brian_era_spec():
    from lsmarm.liquid import brian_era_liquid

    return brian_era_liquid()


@pytest.fixture(scope="session")
def author_data():
    """The author's published data folder, or skip: LSMARM_AUTHOR_DATA, else ../shared/author-data beside
    the repository when it exists (the path the Makefile and CI pass; README.md)."""
    p = os.environ.get("LSMARM_AUTHOR_DATA")
    if not p:
        guess = Path(__file__).resolve().parents[2] / "shared" / "author-data"
        p = str(guess) if guess.exists() else ""
    if not p or not Path(p).exists():
        pytest.skip("author data not available: set LSMARM_AUTHOR_DATA to ../shared/author-data")
    return Path(p)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
