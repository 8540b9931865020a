"""Shared fixtures of the simulator tests: small scenarios and one short simulated bag."""
from __future__ import annotations

import copy

import pytest

from mls_sim.scenario import load_scenario, scenario_from_dict


def level_static(scene: dict | None = None, stand_s: float = 6.0, **walk) -> dict:
    """A scenario standing still and level (roll = pitch = yaw = 0) for stand_s seconds."""
    w = {"roll_deg": 0.0, "pitch_deg": 0.0, "start_yaw_deg": 0.0,
         "legs": [{"kind": "stand", "duration_s": stand_s}]}
    w.update(walk)
    return {"name": "level-static", "scene": scene if scene is not None else {}, "walk": w}


@pytest.fixture(scope="session")
def default_scenario():
    return load_scenario()


@pytest.fixture(scope="session")
def short_bag(tmp_path_factory):
    """The default scenario, 4 s of data, written once for the contract tests."""
    from mls_sim.simulate import simulate

    out = tmp_path_factory.mktemp("sim") / "bag"
    res = simulate(None, out, duration_s=4.0, seed=3, progress=False)
    return out, res


@pytest.fixture
def scenario_dict():
    return copy.deepcopy(level_static())


def make(doc: dict):
    return scenario_from_dict(doc, "test-scenario")
