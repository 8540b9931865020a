"""Shared fixtures of the calibration tests: the shipped fields."""
from pathlib import Path

import pytest

from mls_georef.calibrate.field import load_field

FIELDS = Path(__file__).resolve().parents[2] / "config" / "fields"


@pytest.fixture(scope="session")
def paper_field():
    return load_field(FIELDS / "paper.yaml")


@pytest.fixture(scope="session")
def fig6_fields():
    return load_field(FIELDS / "fig6_field1.yaml"), load_field(FIELDS / "fig6_field2.yaml")
