"""The mls simulator: scenario -> truth motion -> sensor models -> one rosbag2 bag with truth.

API (details in each module):
- ``mls_sim.simulate.simulate(scenario=None, out, duration_s=None, seed=None, truth_points=None,
  overwrite=False, progress=True) -> SimResult`` writes the bag (the function is not re-exported
  here: it would shadow the module ``mls_sim.simulate``);
- ``truth_trajectory(scenario=None, t_ns=None, rate_hz=200.0) -> mls.trajectory.Trajectory``;
  ``truth_motion(scenario) -> TruthMotion`` (exact pose/derivatives/IMU at any time);
  ``truth_from_bag(bag, t_ns=None)``, ``motion_from_bag(bag)``, ``scenario_from_bag(bag)``;
- ``sensor_streams(scenario=None, duration_s=None, seed=None, noise=True) -> Streams`` (per-sensor
  event arrays: imu, mag, gnss, compass, timing; ``.scans()`` yields ScanChunk);
- ``load_scenario(path=None) -> Scenario`` (mls_sim.scenario), ``Scene`` / ``load_scene`` (mls_sim.scene).
The device emulators live in mls_sim.emulators.
"""
from mls_sim.scenario import Scenario, ScenarioError, load_scenario, parse_scenario, scenario_from_dict
from mls_sim.scene import Scene, SceneError, Surface, load_scene, scene_from_yaml
from mls_sim.simulate import (SimResult, SimulateError, Streams, motion_from_bag, scenario_from_bag, sensor_streams,
                              truth_from_bag, truth_motion, truth_trajectory)

__all__ = ["Scenario", "ScenarioError", "load_scenario", "parse_scenario", "scenario_from_dict", "Scene",
           "SceneError", "Surface", "load_scene", "scene_from_yaml", "SimResult", "SimulateError", "Streams",
           "motion_from_bag", "scenario_from_bag", "sensor_streams", "truth_from_bag",
           "truth_motion", "truth_trajectory"]
