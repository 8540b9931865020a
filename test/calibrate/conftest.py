"""Fixtures of test/calibrate (their helpers live in calibrate_helpers.py: a unique module name, because
several test folders have a conftest.py and `from conftest import` would pick any of them)."""
from calibrate_helpers import paper_field, fig6_fields  # noqa: F401
