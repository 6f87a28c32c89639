"""Shared fixtures: the two-link arm and its closed-form regressor; the test session's own
oft cache folder (OFT_CACHE_DIR), so that tests never write into the user's ~/.cache."""

import os
import tempfile

import numpy as np
import pytest

from oft_control.regressor.two_link import TwoLinkRegressor
from oft_control.model.catalog import load_robot


def pytest_configure(config):
    """One fresh cache folder for the session and every process it starts."""
    os.environ["OFT_CACHE_DIR"] = tempfile.mkdtemp(prefix="oft-test-cache-")


@pytest.fixture(scope="session")
def two_link():
    """The bundled reference arm (fresh copy per use is cheap: call .copy() to mutate)."""
    return load_robot("two_link")


@pytest.fixture(scope="session")
def closed_form():
    """The closed-form 5-parameter regressor of the two-link arm."""
    return TwoLinkRegressor()


@pytest.fixture
def rng():
    """A seeded generator (each test gets the same stream)."""
    return np.random.default_rng(20061213)
