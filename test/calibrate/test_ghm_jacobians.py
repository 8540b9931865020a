"""Analytic Jacobians A = ∂ψ/∂x and B = ∂ψ/∂l of g1 (polar and Cartesian) and g2 against
central differences of the conditions themselves."""
import numpy as np
import pytest

from mls_georef.calibrate import ghm
from mls_georef.calibrate.field import simulate_problem
from mls_georef.calibrate.observations import TlsCartesianObs


def _problem(paper_field):
    sim = simulate_problem(paper_field, np.random.default_rng(0))
    p = sim.problem
    xyz = p.tls_polar.xyz()[:50]
    p.tls_cart = TlsCartesianObs(xyz, np.diag([1e-6, 2e-6, 3e-6]), p.tls_polar.plane[:50])
    return p


def _blocks(prob):
    lay = ghm.Layout(prob.n_planes, prob.n_stations, prob.plane_names, prob.poses.names)
    return lay, ghm._blocks(prob, lay, 64)


def _g(blk, x, ch, l0):
    """Condition values ψ(x, l0) (w with l = l0)."""
    blk.l0[ch[0]] = l0
    keep = blk.l[ch[0]].copy()
    blk.l[ch[0]] = l0
    w = blk.linearize(x, ch, {}).w
    blk.l[ch[0]] = keep
    return w


@pytest.mark.parametrize("kind", ["laser", "tls_polar", "tls_cart", "pose"])
def test_jacobians_match_central_differences(paper_field, kind):
    prob = _problem(paper_field)
    lay, blocks = _blocks(prob)
    rng = np.random.default_rng(1)
    x = ghm.initial_x(prob) + rng.normal(0, 1e-3, lay.u)   # off the solution: full Jacobians
    blk = next(b for b in blocks if b.kind == kind)
    for ch in blk.chunk_list[:: max(1, len(blk.chunk_list) // 5)]:
        l0 = blk.l[ch[0]] + rng.normal(0, 1e-4, blk.l[ch[0]].shape)
        blk.l0[ch[0]] = l0
        lin = blk.linearize(x, ch, {})
        cols = ch[1]
        h = 1e-6
        for c, col in enumerate(cols):
            xp, xm = x.copy(), x.copy()
            xp[col] += h
            xm[col] -= h
            num = (_g(blk, xp, ch, l0) - _g(blk, xm, ch, l0)) / (2 * h)
            np.testing.assert_allclose(lin.A[:, c], num, rtol=1e-6, atol=1e-7)
        for o in range(blk.l.shape[1]):
            lp, lm = l0.copy(), l0.copy()
            lp[:, o] += h
            lm[:, o] -= h
            num = (_g(blk, x, ch, lp) - _g(blk, x, ch, lm)) / (2 * h)
            np.testing.assert_allclose(lin.B[:, o], num, rtol=1e-6, atol=1e-7)


def test_rotation_derivatives_are_those_of_the_contract_rotation():
    from mls.frames import boresight_matrix
    a = np.radians([89.53, -0.63, 119.49])
    r, d = ghm.rot_xyz(*a)
    np.testing.assert_allclose(r, boresight_matrix(*np.degrees(a)), atol=1e-14)
    np.testing.assert_allclose(r @ [1, 0, 0], [-0.4922, 0.8704, 0.0110], atol=1e-4)
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1e-6
        num = (ghm.rot_xyz(*(a + e))[0] - ghm.rot_xyz(*(a - e))[0]) / 2e-6
        np.testing.assert_allclose(d[i], num, atol=1e-8)
