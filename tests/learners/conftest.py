"""Fixtures of the learner tests (built once per session: the tables are read-only)."""

from __future__ import annotations

import pytest

from tests.learners.helpers import make_linear_tables, make_outlier_tables


@pytest.fixture(scope="session")
def linear_tables():
    return make_linear_tables()


@pytest.fixture(scope="session")
def outlier_tables():
    return make_outlier_tables()
