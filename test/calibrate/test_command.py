"""`mls calibrate simulate` / `run` end to end on a simulated survey written to disk."""
import argparse

import numpy as np
import pytest
import yaml

from mls_georef.calibrate import command
from mls_georef.calibrate.survey import SurveyError, find_static_windows, load_survey, write_survey
from mls_georef.calibration import load_calibration

from calibrate_helpers import FIELDS


def _parse(argv):
    p = argparse.ArgumentParser()
    command.add_arguments(p)
    return p.parse_args(argv)


def test_help_teaches_inputs_outputs_and_an_example(capsys):
    for sub in ("run", "simulate"):
        with pytest.raises(SystemExit):
            _parse([sub, "--help"])
        out = capsys.readouterr().out
        assert "example:" in out and ("FIELD.yaml" in out or "SURVEY.yaml" in out)
    assert command.__doc__.splitlines()[0]


@pytest.mark.slow
def test_simulate_compare_and_run_on_the_written_survey(tmp_path, paper_field, capsys):
    args = _parse(["simulate", str(FIELDS / "fig6_field1.yaml"), "--compare", str(FIELDS / "fig6_field2.yaml"),
                   "-o", str(tmp_path / "sim")])
    assert command.run(args) == 0
    out = capsys.readouterr().out
    assert "side by side" in out and "mean pitch redundancy" in out
    assert (tmp_path / "sim" / "report.md").exists() and (tmp_path / "sim" / "correlations.png").exists()

    survey = write_survey(paper_field, tmp_path / "survey", scans=12, seed=4)
    args = _parse(["run", str(survey), "-o", str(tmp_path / "out")])
    assert command.run(args) == 0
    cal = load_calibration(tmp_path / "out" / "calibration.yaml")      # georef's loader accepts it
    truth = paper_field.calib
    est = np.concatenate([cal.lever_arm_m, np.radians(cal.boresight_deg)])
    z = (est - truth) / cal.sigma
    assert np.all(np.abs(z) < 3.5), z
    assert cal.correlation is not None and np.allclose(np.diag(cal.correlation), 1)
    assert np.all(cal.sigma_lever_m < 0.006) and np.all(cal.sigma_boresight_deg < 0.15)
    rep = (tmp_path / "out" / "report.md").read_text()
    for key in ("Correlation matrix", "Global test", "partial redundancies", "Points used per plane",
                "VCE estimable", "outliers"):
        assert key in rep
    assert (tmp_path / "out" / "correlation.png").stat().st_size > 1000


def test_assignment_rejects_background_and_respects_crop(tmp_path, fig6_fields):
    fs = fig6_fields[1]
    path = write_survey(fs, tmp_path / "s", scans=4, seed=2, background=1.0)
    s = load_survey(path)
    from mls_georef.calibrate.survey import assign_and_average
    a = assign_and_average(s)
    # every kept step is a plane step (background returns are 8-25 m away from every plane)
    from mls_georef.calibrate.field import station_returns
    n_true = sum(station_returns(fs, k)[0].size for k in range(len(fs.station_names)))
    assert a.laser.n <= n_true and a.laser.n > 0.8 * n_true
    s.stations[0].crop = [[0, 540]]
    b = assign_and_average(s)
    steps0 = np.rint(b.laser.a[b.laser.station == 0] / (2 * np.pi / 1440)) + 540
    assert steps0.max() <= 540


def test_bad_survey_is_a_named_error(tmp_path, paper_field):
    path = write_survey(paper_field, tmp_path / "s", scans=2)
    doc = yaml.safe_load(path.read_text())
    doc["mls_calibration_survey"]["planes"][0]["tls_polar"] = "planes/missing.csv"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(SurveyError, match="missing.csv"):
        load_survey(path)
    (tmp_path / "s" / "planes" / "missing.csv").write_text("se_m,ze_deg\n1,2\n")
    with pytest.raises(SurveyError, match="missing column"):
        load_survey(path)


def test_static_windows_found_from_trajectory():
    t = np.arange(0, 300, 0.01)
    xyz = np.zeros((t.size, 3))
    moving = (t > 60) & (t < 90) | (t > 200) & (t < 215)
    xyz[:, 0] = np.cumsum(np.where(moving, 0.5, 0.0)) * 0.01
    rpy = np.zeros((t.size, 3))
    w = find_static_windows(t, xyz, rpy, min_duration_s=30)
    assert len(w) == 3
    assert abs(w[0][0] - 0) < 1 and abs(w[0][1] - 60) < 1.5
    assert abs(w[1][0] - 90) < 1.5 and abs(w[1][1] - 200) < 1.5
    assert abs(w[2][0] - 215) < 1.5
