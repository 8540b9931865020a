"""Update Jacobians and the error-state transition against numerical differentiation."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mls_fusion import kernels as K
from mls_fusion import models as M
from mls_fusion.params import FusionParams
from mls_fusion.state import apply_correction, difference, make_state


def state(seed=1):
    rng = np.random.default_rng(seed)
    att = Rotation.from_euler("xyz", rng.uniform([-0.3, -0.3, -3.0], [0.3, 0.3, 3.0]))
    x = make_state(math.radians(47.3), math.radians(8.5), 430.0, rng.normal(0, 1.5, 3), att,
                   rng.normal(0, 1e-4, 3), rng.normal(0, 1e-2, 3))
    x[16:22] = rng.normal(0, 3e-4, 6)
    return x


def numeric_H(fun, x):
    cols = []
    for j in range(21):
        e = np.zeros(21)
        eps = 1e-3 if j < 6 else 1e-6
        e[j] = eps
        cols.append(-(fun(apply_correction(x, e)) - fun(apply_correction(x, -e))) / (2 * eps))
    return np.stack(cols, -1)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_gnss_lever_arm_jacobian(seed):
    x = state(seed)
    lever = np.array([0.12, -0.34, 0.56])
    z = (x[0] + 1e-7, x[1] - 2e-7, x[2] + 0.3)
    r, H = M.gnss_position(x, *z, lever)
    Hn = numeric_H(lambda xx: M.gnss_position(xx, *z, lever)[0], x)
    np.testing.assert_allclose(H, Hn, atol=2e-6)
    assert np.abs(H[:, 6:9]).max() > 0.1   # the lever arm couples the attitude


@pytest.mark.parametrize("seed", [1, 2])
def test_baseline_jacobian(seed):
    x = state(seed)
    b_body = np.array([0.05, 0.9, 0.02])
    z = np.array([0.3, 0.8, 0.1])
    r, H = M.baseline_vector(x, z, b_body)
    Hn = numeric_H(lambda xx: M.baseline_vector(xx, z, b_body)[0], x)
    np.testing.assert_allclose(H, Hn, atol=1e-7)


@pytest.mark.parametrize("seed", [1, 2])
def test_mag_heading_jacobian(seed):
    x = state(seed)
    m = np.array([2.1e-5, -0.4e-5, -4.3e-5])
    r, H, hz = M.mag_heading(x, m, math.radians(3.0))
    Hn = numeric_H(lambda xx: M.mag_heading(xx, m, math.radians(3.0))[0], x)
    np.testing.assert_allclose(H, Hn, atol=1e-6)
    assert np.abs(H[0, 6:9]).max() > 0.5


def test_transition_matches_nonlinear_propagation():
    """Phi of the covariance propagation == d(nonlinear mechanization)/d(error state), column by column."""
    prm = FusionParams(scale_factors=True).prm_vector()
    x0 = state(4)
    dt = 0.005
    n = 200  # 1 s, nodes every 10 ms
    wb = np.array([0.1, -0.05, 0.3])
    fb = np.array([1.0, 0.5, 9.9])

    def propagate(x, with_phi):
        x = x.copy()
        w = np.zeros(K.NW)
        P = np.zeros((21, 21))
        Phi = np.eye(21)
        for i in range(n):
            K.mech_step(x, w, wb * dt, fb * dt, dt)
            if i % 2 == 1 and with_phi:
                K.cov_node(x, w, P, Phi, prm)
            elif i % 2 == 1:
                w[6:37] = 0.0
        return x, Phi

    xe, Phi = propagate(x0, True)
    eps = {0: 1.0, 3: 0.05, 6: 1e-3, 9: 1e-5, 12: 1e-3, 15: 1e-4, 18: 1e-4}
    for j in range(21):
        e = np.zeros(21)
        e[j] = eps[3 * (j // 3)]
        xp, _ = propagate(apply_correction(x0, e), False)
        xm, _ = propagate(apply_correction(x0, -e), False)
        col = (difference(xp, xe) - difference(xm, xe)) / (2 * e[j])
        err = np.abs(col - Phi[:, j])
        tol = 0.01 * np.abs(Phi[:, j]).max() + 1e-7 * np.array([1.0] * 6 + [1e-3] * 15) / 1e-3
        assert (err <= tol).all(), (j, np.round(col, 6), np.round(Phi[:, j], 6))


@pytest.mark.parametrize("seed", [1, 2])
def test_zero_rate_jacobian(seed):
    x = state(seed)
    wm = np.array([1e-4, -2e-4, 3e-5])
    r, H = M.zero_rate(x, wm)
    Hn = numeric_H(lambda xx: M.zero_rate(xx, wm)[0], x)
    np.testing.assert_allclose(H, Hn, atol=1e-10, rtol=1e-6)
    assert np.abs(H[:, 6:9]).max() > 1e-6
