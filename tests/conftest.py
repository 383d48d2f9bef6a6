"""Shared fixtures."""

from __future__ import annotations

import pytest

from ewb_mj.model.params import BrakeParameters, nominal_parameters


@pytest.fixture(scope="session")
def params() -> BrakeParameters:
    return nominal_parameters()
