"""Fixtures for every test; the plain helpers are in tests/helpers.py (``from tests.helpers import``)."""

import pytest

from tests.helpers import REPO, run_harness


@pytest.fixture
def harness_cli():
    return run_harness


@pytest.fixture
def repo_root():
    return REPO
