"""Shared fixtures for m3imic_core tests (shared_data: the repository's conftest.py)."""

import pytest


@pytest.fixture(scope="session")
def model():
    from m3imic_core import scene

    return scene.load_model()
