"""Shared, read-only fixtures: the paper arm, its 75 demonstrations and the MPG learned from them.

Session-scoped because learning takes about a second; tests must not modify them.
"""

import os

import pytest

# Two cores, shared: one BLAS thread per process, so parallel test workers do not oversubscribe them.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from lfdpso_pin import MPG, load_robot, make_demonstrations  # noqa: E402


@pytest.fixture(scope="session")
def arm():
    return load_robot("paper-arm")


@pytest.fixture(scope="session")
def robot(arm):
    return arm


@pytest.fixture(scope="session")
def demos(arm):
    return make_demonstrations(arm)


@pytest.fixture(scope="session")
def mpg(demos):
    return MPG().fit(demos.queries, demos)
