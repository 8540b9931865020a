"""The paper's Figure 6/7 lesson: when α's axis lines up with the pitch axis and only two planes
see rotations about it (field 1), α is weak and the pitch observations have small partial
redundancies; the refined field 2 (P1 and P7 made sensitive) fixes both."""
import numpy as np

from mls_georef.calibrate.field import predict

ALPHA = 3


def test_field1_alpha_weak_field2_fixes_it(fig6_fields):
    f1, f2 = fig6_fields
    # the mounting: the laser's x axis (α's rotation axis) is base_link y, the pitch axis
    from mls.frames import boresight_matrix
    np.testing.assert_allclose(boresight_matrix(*np.degrees(f1.boresight)) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    p1, p2 = predict(f1), predict(f2)
    rule = np.radians(0.05) / np.sqrt(len(f1.station_names))   # σφθ/√#ST
    assert p1.sigma[ALPHA] > 1.4 * p2.sigma[ALPHA]
    assert p1.sigma[ALPHA] > 1.6 * rule and p2.sigma[ALPHA] < 1.3 * rule
    # pitch redundancies small in field 1, and smaller than roll/yaw there
    pitch1, pitch2 = p1.r_att[:, 1].mean(), p2.r_att[:, 1].mean()
    assert pitch1 < 0.4 and pitch2 > 1.5 * pitch1
    assert pitch1 < p1.r_att[:, 0].mean() and pitch1 < p1.r_att[:, 2].mean()
    # field 1: only P2 and P6 carry the information on α; field 2 adds P1 and P7
    s1, s2 = p1.sensitivity[:, ALPHA], p2.sensitivity[:, ALPHA]
    assert s1[[1, 5]].sum() > 0.9
    assert s2[[0, 6]].sum() > 0.4
    # the lever arms are untouched by this (σxyz/√#ST in both)
    np.testing.assert_allclose(p1.sigma[:3] * 2 / 0.01, 1, atol=0.03)
    np.testing.assert_allclose(p2.sigma[:3] * 2 / 0.01, 1, atol=0.03)
