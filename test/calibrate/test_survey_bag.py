"""`mls calibrate run` on bags: a simulated calibration survey (config/scenarios/calibration_survey.yaml)
-> station windows found from the fused trajectory -> adjustment; the truth is the bag's
mls.truth_calibration and the scenario's station list; the loop is closed on a simulated walk."""
import argparse
from pathlib import Path

import numpy as np
import pytest
import yaml

from mls import contract
from mls.bags import open_bag
from mls_georef.calibrate import command
from mls_georef.calibrate.bags import BagSurveyError
from mls_georef.calibration import load_calibration, parse_calibration

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def _parse(argv):
    p = argparse.ArgumentParser()
    command.add_arguments(p)
    return p.parse_args([str(a) for a in argv])


@pytest.fixture(scope="module")
def survey_bag(tmp_path_factory):
    """The shipped survey scenario simulated (10 stations, ~111 s) and its TLS planes."""
    from mls_sim.simulate import simulate
    d = tmp_path_factory.mktemp("survey")
    simulate(SCENARIOS / "calibration_survey.yaml", d / "bag", overwrite=True, progress=False)
    assert command.run(_parse(["simulate-tls", d / "bag", "-o", d / "tls"])) == 0
    with open_bag(d / "bag") as b:
        truth = parse_calibration(b.custom_data[contract.META_TRUTH_CALIBRATION])
        believed = parse_calibration(b.custom_data[contract.META_CALIBRATION])
    return d, truth, believed


@pytest.fixture(scope="module")
def bag_calibration(survey_bag):
    """`mls calibrate run BAG --planes PLANES.yaml -o OUT` on the survey bag: (OUT, its stdout)."""
    import contextlib
    import io
    d = survey_bag[0]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert command.run(_parse(["run", d / "bag", "--planes", d / "tls" / "planes.yaml", "-o", d / "out"])) == 0
    return d / "out", buf.getvalue()


def _vec(cal):
    return np.concatenate([cal.lever_arm_m, np.radians(cal.boresight_deg)])


@pytest.mark.slow
def test_bag_survey_recovers_the_true_calibration(survey_bag, bag_calibration):
    d, truth, believed = survey_bag
    assert np.abs(_vec(believed) - _vec(truth)).max() > 0.004      # the run starts off the truth
    out = bag_calibration[1]
    cal = load_calibration(d / "out" / "calibration.yaml")
    z = (_vec(cal) - _vec(truth)) / np.concatenate([cal.sigma_lever_m, np.radians(cal.sigma_boresight_deg)])
    print(f"(est - truth)/sigma = {np.round(z, 2)}; sigma {cal.sigma_lever_m * 1e3} mm {cal.sigma_boresight_deg} deg")
    assert np.all(np.abs(z) < 3), z
    assert np.all(cal.sigma_lever_m <= 0.0045) and np.all(cal.sigma_boresight_deg <= 0.12)   # the paper's level
    assert np.all(cal.sigma_lever_m > 1e-5)                                                 # not degenerate
    # the stations found are the scenario's ten dwells (each window inside its true dwell)
    sc = yaml.safe_load((SCENARIOS / "calibration_survey.yaml").read_text())["walk"]["stations"]
    t = []
    for k, s in enumerate(sc):
        t0 = (t[-1][1] + s["move_s"]) if k else 0.0
        t.append((t0, t0 + s["dwell_s"]))
    assert "10 stations" in out
    rep = (d / "out" / "report.md").read_text()
    rows = [r.split("|") for r in rep.splitlines() if r.startswith("| ST") and r.split("|")[2].strip() == "bag"]
    assert len(rows) == 10
    with open_bag(d / "bag") as b:
        off = (b.start_ns - _scenario_start_ns(d / "bag")) * 1e-9     # bag start relative to t = 0
    for (a, e), r in zip(t, rows):
        s0, s1 = float(r[3]) + off, float(r[4]) + off
        assert a - 0.05 <= s0 < s1 <= e + 0.05 and s1 - s0 > 0.6 * (e - a), (a, e, s0, s1)


def _scenario_start_ns(bag):
    from mls_sim.simulate import scenario_from_bag
    return scenario_from_bag(bag).start_ns


@pytest.mark.slow
def test_truth_poses_and_given_windows(survey_bag, tmp_path):
    d, truth, _ = survey_bag
    win = tmp_path / "windows.yaml"
    win.write_text(yaml.safe_dump({"mls_calibration_stations": {"version": 1, "stations": [
        {"name": f"W{k}", "start_s": a, "end_s": a + 5.0} for k, a in enumerate([4.0, 17.0, 28.0, 39.0, 50.0,
                                                                                 61.0, 72.0, 83.0, 94.0, 105.0])]}}))
    args = _parse(["run", d / "bag", "--planes", d / "tls" / "planes.yaml", "-o", tmp_path / "out",
                   "--truth-poses", "--stations", win, "--no-vce"])
    assert command.run(args) == 0
    cal = load_calibration(tmp_path / "out" / "calibration.yaml")
    z = (_vec(cal) - _vec(truth)) / np.concatenate([cal.sigma_lever_m, np.radians(cal.sigma_boresight_deg)])
    assert np.all(np.abs(z) < 3), z
    assert "| W9 |" in (tmp_path / "out" / "report.md").read_text()


def test_bag_input_errors_are_named(survey_bag, tmp_path):
    d, _, _ = survey_bag
    with pytest.raises(command.CalibrateArgumentError, match="--planes"):
        command.run(_parse(["run", d / "bag", "-o", tmp_path / "o"]))
    with pytest.raises(BagSurveyError, match="no such bag"):
        command.run(_parse(["run", tmp_path / "nobag", "--planes", d / "tls" / "planes.yaml", "-o", tmp_path / "o"]))
    win = tmp_path / "w.yaml"
    win.write_text(yaml.safe_dump({"mls_calibration_stations": {"version": 1, "stations": [
        {"name": "A", "bag": "other", "start_s": 1.0, "end_s": 3.0}]}}))
    with pytest.raises(BagSurveyError, match="bag 'other'"):
        command.run(_parse(["run", d / "bag", "--planes", d / "tls" / "planes.yaml", "--stations", win,
                            "-o", tmp_path / "o", "--truth-poses"]))
    with pytest.raises(command.CalibrateArgumentError, match="--pose-noise needs --truth-poses"):
        command.run(_parse(["run", d / "bag", "--planes", d / "tls" / "planes.yaml", "-o", tmp_path / "o",
                            "--pose-noise", 0.01, 0.1, 0.2]))
    # a walk that never stands still long enough has no station
    with pytest.raises(BagSurveyError, match="no static station found"):
        command.run(_parse(["run", d / "bag", "--planes", d / "tls" / "planes.yaml", "-o", tmp_path / "o",
                            "--truth-poses", "--min-still-s", 500]))


def test_simulated_tls_points_lie_on_the_scene_targets(survey_bag):
    d, _, _ = survey_bag
    from mls_georef.calibrate.bags import load_planes
    from mls_sim.simulate import scenario_from_bag
    names, pol, cart, sig = load_planes(d / "tls" / "planes.yaml")
    assert cart is None and len(names) == 8
    targets = {t["name"]: t for t in scenario_from_bag(d / "bag").scene.spec["targets"]}
    xyz = pol.xyz()
    for j, n in enumerate(names):
        t = targets[n]
        nv = np.asarray(t["normal"], float) / np.linalg.norm(t["normal"])
        dist = (xyz[pol.plane == j] - np.asarray(t["centre_m"])) @ nv
        assert np.abs(dist).max() < 0.01 and 0.0002 < dist.std() < 0.003      # on the plane, with TLS noise
        r = np.linalg.norm(xyz[pol.plane == j] - np.asarray(t["centre_m"]), axis=1)
        assert r.max() < np.hypot(0.3, 0.45)


@pytest.mark.slow
def test_closing_the_loop_on_bags(survey_bag, bag_calibration, tmp_path):
    """Calibrate on the survey bag, georeference a simulated walk with the same true mounting:
    the cloud's RMS against the true scene is at most 1.2x the RMS with the true calibration."""
    from mls.process import process
    from mls_georef.calibration import Calibration, dump_calibration
    from mls_sim.scenario import load_scenario
    from mls_sim.simulate import simulate
    d, truth, _ = survey_bag
    out = bag_calibration[0]
    walk = load_scenario(SCENARIOS / "tiny.yaml")
    wt = walk["calibration"]
    assert np.allclose(wt["lever_arm_m"], truth.lever_arm_m) and np.allclose(wt["boresight_deg"], truth.boresight_deg)
    dump_calibration(Calibration(truth.lever_arm_m, truth.boresight_deg), tmp_path / "true.yaml")
    simulate(walk, tmp_path / "walk", overwrite=True, progress=False)
    rms = {}
    for name, cal in (("true", tmp_path / "true.yaml"), ("est", out / "calibration.yaml")):
        rep = process(tmp_path / "walk", tmp_path / name, calibration=cal, progress=False)
        rms[name] = rep["cloud_vs_scene"]["rms_m"]
    print(f"cloud RMS vs true surfaces: true calibration {rms['true']:.4f} m, estimated {rms['est']:.4f} m")
    assert rms["est"] <= 1.2 * rms["true"], rms


@pytest.mark.slow
def test_two_bags_are_one_survey(survey_bag, tmp_path):
    d, truth, _ = survey_bag
    (tmp_path / "second").symlink_to(d / "bag", target_is_directory=True)
    args = _parse(["run", d / "bag", tmp_path / "second", "--planes", d / "tls" / "planes.yaml",
                   "-o", tmp_path / "out", "--truth-poses", "--no-vce", "--assign", 0.08, 0.03])
    assert command.run(args) == 0
    rep = (tmp_path / "out" / "report.md").read_text()
    assert "| bag:ST10 | bag |" in rep and "| second:ST10 | second |" in rep
    cal = load_calibration(tmp_path / "out" / "calibration.yaml")
    z = (_vec(cal) - _vec(truth)) / np.concatenate([cal.sigma_lever_m, np.radians(cal.sigma_boresight_deg)])
    assert np.all(np.abs(z) < 3), z


def test_station_walk_stands_at_the_given_poses():
    """walk.stations: during each dwell the truth is the station's pose, still; moves are smooth."""
    from mls_sim.scenario import load_scenario
    from mls_sim.simulate import truth_motion
    sc = load_scenario(SCENARIOS / "calibration_survey.yaml")
    m = truth_motion(sc)
    t0 = 0.0
    for k, s in enumerate(sc["walk"]["stations"]):
        t0 += s["move_s"] if k else 0.0
        tt = np.linspace(t0 + 0.2, t0 + s["dwell_s"] - 0.2, 7)
        kin = m.kinematics(tt)
        assert np.abs(kin.pos - np.asarray(s["position_m"])).max() < 1e-4
        d = (kin.rpy - np.radians(s["rpy_deg"]) + np.pi) % (2 * np.pi) - np.pi
        assert np.abs(np.degrees(d)).max() < 1e-3
        assert np.abs(kin.vel).max() < 1e-3 and np.abs(np.degrees(kin.rpy_dot)).max() < 0.01
        t0 += s["dwell_s"]
    assert abs(m.duration_s - t0) < 1e-9
    moving = m.kinematics(np.linspace(0, t0, 4000))
    assert np.degrees(np.abs(moving.rpy_dot)).max() < 200       # turns of ~180 deg in 3 s, no jumps


@pytest.mark.slow
def test_paper_pose_errors_give_the_papers_precision(survey_bag, tmp_path):
    """Station-pose errors drawn per station with the paper's Table 1 σ (σxyz 10.5 mm, σφθ 0.16°,
    σψ 0.32°) onto the true poses: the pose errors dominate, the estimate stays within 3σ of the
    truth and σ lands at the paper's level (lever arms ≤ 4.5 mm, boresight ≤ 0.12°)."""
    d, truth, _ = survey_bag
    args = _parse(["run", d / "bag", "--planes", d / "tls" / "planes.yaml", "-o", tmp_path / "out",
                   "--truth-poses", "--pose-noise", 0.0105, 0.16, 0.32, "--tie-yaw", "--seed", 5])
    assert command.run(args) == 0
    cal = load_calibration(tmp_path / "out" / "calibration.yaml")
    z = (_vec(cal) - _vec(truth)) / np.concatenate([cal.sigma_lever_m, np.radians(cal.sigma_boresight_deg)])
    assert np.all(np.abs(z) < 3), z
    assert np.all(cal.sigma_lever_m <= 0.0045) and np.all(cal.sigma_boresight_deg <= 0.12)
    assert np.all(cal.sigma_lever_m >= 0.0015) and np.all(cal.sigma_boresight_deg >= 0.02)   # pose-limited
