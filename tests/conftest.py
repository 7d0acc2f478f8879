"""Shared fixtures: the built-in map, and the reference data folder when it sits beside the checkout."""

from pathlib import Path

import pytest

import cimkit

SHARED = Path(__file__).resolve().parents[2] / "shared"


@pytest.fixture(scope="session")
def ulm_lehr() -> cimkit.Map:
    return cimkit.Map.builtin("ulm-lehr")
