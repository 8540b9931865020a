"""Two-pass precision against what the per-point covariances predict (issue 7), mls_georef.evaluate.predict.

The closed-form cases check the prediction and the two-pass pairing on synthetic planes; the walk
case splits the default street walk (out and back on the same street) into its two passes and
requires the measured RMS of the two-pass distances to match sqrt(mean(nᵀ(C_A + C_B)n)) within 20 %.
"""
import dataclasses
import math

import numpy as np
import pytest

from mls_georef.evaluate import CloudReference, evaluate_cloud
from mls_georef.evaluate.predict import (PredictError, normal_variance, predict_two_pass, split_passes,
                                         two_pass_prediction)


def dense_plane(rng, sigma_n, sigma_t, spacing=0.01, size=1.5):
    """A horizontal plane sampled on a jittered grid as dense as the noise (like an MLS cloud), with
    N(0, sigma_n) along the normal z and N(0, sigma_t) along x; covariance diag(sigma_t², 0, sigma_n²)."""
    g = np.arange(0, size, spacing)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + rng.uniform(-spacing / 2, spacing / 2, (len(g) ** 2, 2))
    e = np.column_stack([rng.normal(0, sigma_t, len(xy)), np.zeros(len(xy)), rng.normal(0, sigma_n, len(xy))])
    cov = np.zeros((len(xy), 3, 3))
    cov[:, 0, 0], cov[:, 2, 2] = sigma_t**2, sigma_n**2
    return np.column_stack([xy, np.zeros(len(xy))]) + e, cov


def test_normal_variance_is_the_quadratic_form():
    rng = np.random.default_rng(0)
    L = rng.normal(size=(50, 3, 3))
    C = L @ np.swapaxes(L, 1, 2)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    v = normal_variance(C, n)
    assert np.allclose(v, [ni @ Ci @ ni for ni, Ci in zip(n, C)])
    with pytest.raises(PredictError):
        normal_variance(C[:, :2], n)


def test_dense_two_pass_matches_the_covariance_prediction():
    """Two independent passes of a plane sampled as densely as its noise: the measured RMS of d
    equals sqrt(σ_A,n² + σ_B,n²) (only the normal part of C counts, not the 15 mm in-plane noise)."""
    rng = np.random.default_rng(5)
    a, ca = dense_plane(rng, 0.005, 0.015)
    b, cb = dense_plane(rng, 0.004, 0.015)
    inner = np.all((a[:, :2] > 0.2) & (a[:, :2] < 1.3), axis=1)
    a, ca = a[inner], ca[inner]
    res = evaluate_cloud(a, CloudReference(b, method="nearest"), two_pass=True, clip=0.05)
    out = two_pass_prediction(res, ca, lambda i: cb[i], clip_m=0.05)
    expect = math.sqrt(0.005**2 + 0.004**2)
    # the fitted normal tilts by ~2° (noise over a 4 cm patch), so some in-plane variance enters nᵀCn
    assert out["predicted_rms_d_m"] == pytest.approx(expect, rel=0.01)
    assert out["ratio"] == pytest.approx(1.0, abs=0.05)
    assert out["pairs"] > 0.95 * len(a)
    assert out["precision_m"] == pytest.approx(res.report["two_pass"]["precision_m"], rel=1e-9)
    # sqrt(trace C)²/3 would predict sqrt((15² + 5² + 15² + 4²)/3) mm: far off for anisotropic noise
    sa, sb = np.sqrt(np.einsum("nii->n", ca)), np.sqrt(np.einsum("nii->n", cb))
    iso = two_pass_prediction(res, ca, lambda i: cb[i], clip_m=0.05, sigma_a=sa, sigma_b=sb)
    assert iso["isotropic_ratio"] < 0.6


def test_predict_two_pass_inputs():
    d = np.array([0.01, -0.01, np.nan, 0.2])
    v = np.full(4, 0.5e-4)
    out = predict_two_pass(d, v, v, clip_m=0.05)
    assert out["pairs"] == 2 and out["rms_d_m"] == pytest.approx(0.01)
    assert out["predicted_rms_d_m"] == pytest.approx(0.01) and out["ratio"] == pytest.approx(1.0)
    with pytest.raises(PredictError):
        predict_two_pass(d, v[:3], v)
    with pytest.raises(PredictError):
        predict_two_pass(np.full(4, np.nan), v, v)


def test_split_passes_of_an_out_and_back_walk():
    t = np.arange(0, 60.0, 0.01)
    # stand 10 s, 20 s east at 1 m/s, 5 s turning on the spot, 20 s back, stand 5 s
    x = np.interp(t, [0, 10, 30, 35, 55, 60], [0, 0, 20, 20, 0, 0])
    xy = np.column_stack([x, np.zeros_like(x)])
    t_ns = (t * 1e9).astype(np.int64) + 10**18
    pts = np.arange(0, 60.0, 0.1)
    sp = split_passes((pts * 1e9).astype(np.int64) + 10**18, t_ns, xy)
    a_t, b_t = pts[sp.a], pts[sp.b]
    assert a_t.min() >= 9.5 and a_t.max() <= 30.5 and b_t.min() >= 34.5 and b_t.max() <= 55.5   # ±smooth_s/2
    assert 30 <= (sp.t_turn_ns - 10**18) / 1e9 <= 35
    assert len(a_t) > 180 and len(b_t) > 180             # the 1 s speed average trims ~0.5 s per end
    assert not np.any(sp.a & sp.b)
    with pytest.raises(PredictError):
        split_passes(t_ns[:100], t_ns[:100], np.column_stack([t[:100], t[:100]]))   # never comes back


@pytest.mark.slow
def test_two_pass_precision_on_the_default_walk_matches_the_sigma(tmp_path):
    """The default walk out and back on one street, split at the turn; pass A evaluated against
    pass B in two-pass mode. Prediction: each d is measured along the fitted normal n, so
    var(d) = nᵀ(C_A + C_B)n with the full propagated covariances; without the calibration term
    (the simulated calibration is exact, so its covariance is not realised, and a real calibration
    error would be common to both passes)."""
    pytest.importorskip("mls_sim.simulate")
    pytest.importorskip("mls_fusion.offline")
    from mls.bags import open_bag
    from mls_fusion.offline import run_bag
    from mls_georef.evaluate.predict import cloud_covariance
    from mls_georef.georef import as_pose_table
    from mls_georef.offline import georeference_bag, resolve_calibration
    from mls_georef.params import georef_params
    from mls_sim.simulate import simulate

    simulate(None, tmp_path / "walk", progress=False)
    with open_bag(tmp_path / "walk") as bag:
        fus = run_bag(bag, progress=False)
        cal, _ = resolve_calibration(None, None, bag)
        cloud = georeference_bag(bag, fus.trajectory, cal, progress=False)
    assert fus.smoothed and cloud.extra["calibration_is_truth"] is True
    traj = fus.trajectory
    sp = split_passes(cloud.t_ns, traj.t_ns, traj.pos_map[:, :2])
    A, B = np.flatnonzero(sp.a), np.flatnonzero(sp.b)
    assert len(A) > 500_000 and len(B) > 500_000
    a = np.sort(np.random.default_rng(0).choice(A, 100_000, replace=False))
    res = evaluate_cloud(cloud.xyz[a], CloudReference(cloud.xyz[B], method="nearest"), two_pass=True, clip=0.05)
    pt = as_pose_table(traj)
    noise = dataclasses.replace(georef_params().noise, include_calibration=False)
    out = two_pass_prediction(res, cloud_covariance(cloud, pt, cal, noise, a),
                              lambda i: cloud_covariance(cloud, pt, cal, noise, B[i]), clip_m=0.05,
                              t_ns=cloud.t_ns[a])
    print({k: v for k, v in out.items() if k != "prediction"})
    assert out["pairs"] > 40_000
    assert out["precision_m"] == pytest.approx(res.report["two_pass"]["precision_m"], rel=1e-9)
    assert abs(out["ratio"] - 1.0) <= 0.2, out                    # the 20 %
    assert out["ratio_se"] < 0.1                                  # the 20 % is not within the noise of the check
    # the truth behind it: d is the difference of the two passes' true errors along n
    err = cloud.extra["truth_error"]
    ri, n, d = res.extra["reference_index"], res.extra["reference_normal"], res.distance_m
    ok = (ri >= 0) & (np.abs(d) <= 0.05)
    ok &= np.all(np.isfinite(err[a]), axis=1) & np.all(np.isfinite(err[B[np.maximum(ri, 0)]]), axis=1)
    ea = np.einsum("ij,ij->i", err[a][ok], n[ok])
    eb = np.einsum("ij,ij->i", err[B[ri[ok]]], n[ok])
    assert abs(np.corrcoef(ea, eb)[0, 1]) < 0.15                   # the partner is not selected by its noise
    assert math.sqrt(np.mean((ea - eb) ** 2)) == pytest.approx(out["predicted_rms_d_m"], rel=0.15)
    # the full sigma (with the calibration's covariance) over-predicts: that term is not realised
    full = two_pass_prediction(res, cloud_covariance(cloud, pt, cal, georef_params().noise, a),
                               lambda i: cloud_covariance(cloud, pt, cal, georef_params().noise, B[i]), clip_m=0.05)
    assert full["ratio"] < out["ratio"] - 0.2
