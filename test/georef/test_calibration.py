"""Calibration YAML: the contract's test values, validation errors naming key and file, dump round trip."""
import numpy as np
import pytest

from mls_georef.calibration import (Calibration, CalibrationError, calibration_from_doc, default_calibration_path,
                                    dump_calibration, load_calibration, parse_calibration)

GOOD = """
mls_calibration:
  version: 1
  lever_arm_m:   {x: 0.2563, y: -0.0957, z: -0.0653}
  boresight_deg: {alpha: 89.53, beta: -0.63, gamma: 119.49}
  sigma:         {x_m: 0.0043, y_m: 0.0039, z_m: 0.0041, alpha_deg: 0.089, beta_deg: 0.055, gamma_deg: 0.113}
  correlation:   null
"""


def test_contract_test_values():
    cal = parse_calibration(GOOD)
    np.testing.assert_allclose(cal.R_sb @ [1, 0, 0], [-0.4922, 0.8704, 0.0110], atol=6e-5)
    np.testing.assert_allclose(cal.R_sb @ [0, 0, 1], [0.8705, 0.4922, 0.0082], atol=6e-5)
    # R_s^b = Rz(gamma) Ry(beta) Rx(alpha) written out from the contract's matrices
    a, b, g = np.radians([89.53, -0.63, 119.49])
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    Rz = np.array([[np.cos(g), -np.sin(g), 0], [np.sin(g), np.cos(g), 0], [0, 0, 1]])
    np.testing.assert_allclose(cal.R_sb, Rz @ Ry @ Rx, atol=1e-14)


def test_shipped_file_is_the_papers_table():
    cal = load_calibration(default_calibration_path())
    np.testing.assert_allclose(cal.lever_arm_m, [0.2563, -0.0957, -0.0653])
    np.testing.assert_allclose(cal.boresight_deg, [89.53, -0.63, 119.49])
    np.testing.assert_allclose(cal.sigma_lever_m, [0.0043, 0.0039, 0.0041])
    np.testing.assert_allclose(cal.sigma_boresight_deg, [0.0892, 0.0545, 0.1132])


def test_covariance_from_sigma_and_correlation():
    cal = parse_calibration(GOOD)
    s = np.array([0.0043, 0.0039, 0.0041] + list(np.radians([0.089, 0.055, 0.113])))
    np.testing.assert_allclose(cal.covariance, np.diag(s**2))
    corr = np.eye(6)
    corr[0, 4] = corr[4, 0] = -0.6
    c2 = Calibration(cal.lever_arm_m, cal.boresight_deg, cal.sigma_lever_m, cal.sigma_boresight_deg, corr)
    assert c2.covariance[0, 4] == pytest.approx(-0.6 * s[0] * s[4])


@pytest.mark.parametrize("text, needle", [
    (GOOD.replace("z: -0.0653}", "z: -0.0653, w: 1.0}"), "lever_arm_m.w"),                 # unknown key
    (GOOD.replace("  version: 1\n", ""), "version"),                                        # missing key
    (GOOD.replace("lever_arm_m:", "lever_arm_mm:"), "lever_arm_mm"),                        # wrong unit suffix
    (GOOD.replace("alpha_deg:", "alpha_rad:"), "sigma.alpha_rad"),                          # wrong unit suffix
    (GOOD.replace("alpha: 89.53", "alpha: .nan"), "boresight_deg.alpha"),                   # non-finite
    (GOOD.replace("x_m: 0.0043", "x_m: .inf"), "sigma.x_m"),
    (GOOD.replace("x: 0.2563", "x: 0.2563 m"), "lever_arm_m.x"),                            # unit in the value
    (GOOD.replace("correlation:   null", "correlation: [[1, 0], [0, 1]]"), "correlation"),  # wrong shape
    (GOOD.replace("sigma:  ", "sigmas: "), "sigmas"),
])
def test_errors_name_key_and_file(text, needle):
    with pytest.raises(CalibrationError) as exc:
        parse_calibration(text, source="calib_test.yaml")
    msg = str(exc.value)
    assert needle in msg and "calib_test.yaml" in msg


def test_bad_correlation_matrices():
    base = parse_calibration(GOOD)
    bad = np.eye(6)
    bad[0, 1] = 0.5  # not symmetric
    with pytest.raises(CalibrationError, match="symmetric"):
        Calibration(base.lever_arm_m, base.boresight_deg, correlation=bad)
    bad = np.eye(6) * 2
    with pytest.raises(CalibrationError, match="diagonal"):
        Calibration(base.lever_arm_m, base.boresight_deg, correlation=bad)
    bad = np.eye(6)
    bad[0, 1] = bad[1, 0] = bad[0, 2] = bad[2, 0] = bad[1, 2] = bad[2, 1] = -0.9  # indefinite
    with pytest.raises(CalibrationError, match="semi-definite"):
        Calibration(base.lever_arm_m, base.boresight_deg, correlation=bad)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(CalibrationError, match="nope.yaml"):
        load_calibration(tmp_path / "nope.yaml")


def test_dump_round_trip_with_correlation(tmp_path):
    rng = np.random.default_rng(3)
    A = rng.standard_normal((6, 6))
    cov = A @ A.T
    d = np.sqrt(np.diag(cov))
    corr = cov / np.outer(d, d)
    cal = Calibration(np.array([0.25, -0.1, -0.06]), np.array([89.5, -0.6, 119.5]),
                      np.array([0.004, 0.003, 0.005]), np.array([0.09, 0.05, 0.11]), corr)
    path = tmp_path / "cal.yaml"
    text = dump_calibration(cal, path, comment="estimated by a test")
    assert text.startswith("# estimated by a test")
    back = load_calibration(path)
    np.testing.assert_allclose(back.lever_arm_m, cal.lever_arm_m)
    np.testing.assert_allclose(back.boresight_deg, cal.boresight_deg)
    np.testing.assert_allclose(back.correlation, corr, atol=1e-6)
    np.testing.assert_allclose(back.covariance, cal.covariance, rtol=1e-5, atol=1e-12)
    # and the simulator-style document (plain yaml.safe_dump) reads too
    import yaml

    from mls_georef.calibration import calibration_to_doc
    again = calibration_from_doc(yaml.safe_load(yaml.safe_dump(calibration_to_doc(cal))))
    np.testing.assert_allclose(again.boresight_deg, cal.boresight_deg)


def test_static_transform_for_tf():
    from scipy.spatial.transform import Rotation

    cal = parse_calibration(GOOD)
    t, q = cal.laser_transform()
    p_laser = np.array([3.0, -1.0, 0.2])
    np.testing.assert_allclose(t + Rotation.from_quat(q).apply(p_laser), cal.lever_arm_m + cal.R_sb @ p_laser)
