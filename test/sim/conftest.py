"""Fixtures of test/sim (their helpers live in sim_helpers.py: a unique module name, because
several test folders have a conftest.py and `from conftest import` would pick any of them)."""
from sim_helpers import default_scenario, short_bag, scenario_dict  # noqa: F401
