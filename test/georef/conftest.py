"""Fixtures of test/georef (their helpers live in georef_helpers.py: a unique module name, because
several test folders have a conftest.py and `from conftest import` would pick any of them)."""
from georef_helpers import calibration  # noqa: F401
