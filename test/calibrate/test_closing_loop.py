"""Closing the loop: calibrate on a simulated field survey whose truth is the walk scenario's
mounting, georeference the simulated walk with the estimate, and compare the cloud's RMS against
the true surfaces with the RMS obtained with the true calibration (<= 1.2x)."""
from dataclasses import replace

import numpy as np
import pytest

from mls_georef.calibrate.field import simulate_problem
from mls_georef.calibrate.vce import estimate_variance_components
from mls_georef.calibration import Calibration, dump_calibration

pytestmark = pytest.mark.slow


def calibrate_for_mounting(field, lever_arm_m, boresight_deg, seed: int) -> Calibration:
    """The hook: a calibration of the given true mounting from a noisy survey of ``field``."""
    fs = replace(field, lever_arm=np.asarray(lever_arm_m, float), boresight=np.radians(boresight_deg))
    sim = simulate_problem(fs, np.random.default_rng(seed))
    v = estimate_variance_components(sim.problem)
    r = v.result
    s = r.sigma_calib()
    return Calibration(r.calib[:3], np.degrees(r.calib[3:]), s[:3], np.degrees(s[3:]), r.correlation())


def test_walk_georeferenced_with_estimated_calibration(tmp_path, paper_field):
    sim_mod = pytest.importorskip("mls_sim.simulate")
    process_mod = pytest.importorskip("mls.process")
    from mls_sim.scenario import load_scenario
    from pathlib import Path
    scen_path = Path(__file__).resolve().parents[2] / "config" / "scenarios" / "tiny.yaml"
    sc = load_scenario(scen_path)
    truth = sc.data["calibration"]
    est = calibrate_for_mounting(paper_field, truth["lever_arm_m"], truth["boresight_deg"], seed=7)
    true_cal = Calibration(np.asarray(truth["lever_arm_m"]), np.asarray(truth["boresight_deg"]))
    dump_calibration(est, tmp_path / "est.yaml")
    dump_calibration(true_cal, tmp_path / "true.yaml")
    bag = tmp_path / "bag"
    sim_mod.simulate(scen_path, bag, overwrite=True, progress=False)
    rms = {}
    for name in ("true", "est"):
        rep = process_mod.process(bag, tmp_path / name, calibration=tmp_path / f"{name}.yaml", progress=False)
        rms[name] = rep["cloud_vs_scene"]["rms_m"]
    print(f"cloud RMS vs true surfaces: true calibration {rms['true']:.4f} m, estimated {rms['est']:.4f} m, "
          f"ratio {rms['est'] / rms['true']:.3f}")
    assert rms["est"] <= 1.2 * rms["true"], rms
