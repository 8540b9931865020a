"""The mls simulator: scenario -> truth motion -> sensor models -> one rosbag2 bag with truth.

Public API (see mls_sim.simulate): simulate, truth_trajectory, sensor_streams, load_scenario,
Scene, load_scene. The device emulators live in mls_sim.emulators.
"""
from mls_sim.scenario import Scenario, ScenarioError, load_scenario, parse_scenario, scenario_from_dict
from mls_sim.scene import Scene, SceneError, Surface, load_scene
from mls_sim.simulate import SimResult, Streams, sensor_streams, simulate, truth_motion, truth_trajectory

__all__ = ["Scenario", "ScenarioError", "load_scenario", "parse_scenario", "scenario_from_dict", "Scene",
           "SceneError", "Surface", "load_scene", "SimResult", "Streams", "sensor_streams", "simulate",
           "truth_motion", "truth_trajectory"]
