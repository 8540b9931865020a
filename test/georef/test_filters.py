"""Filters: range limits, intensity threshold, mixed pixels at an edge, self-hit volumes."""
import numpy as np

from mls_georef.calibration import Calibration
from mls_georef.filters import edge_mask, keep_mask, range_mask, self_hit_mask
from mls_georef.params import georef_params

A_MIN, A_INC = -0.75 * np.pi, 2 * np.pi / 1440


def test_range_limits_and_invalid():
    r = np.array([[np.nan, np.inf, -np.inf, 0.05, 0.1, 15.0, 30.0, 30.5]], np.float32)
    np.testing.assert_array_equal(range_mask(r, 0.1, 30.0)[0], [0, 0, 0, 0, 1, 1, 1, 0])


def test_counts_by_reason():
    p = georef_params({"intensity_min": 100.0, "edge_filter": {"enabled": False}})
    r = np.array([[np.nan, 0.05, 5.0, 5.0, 40.0]], np.float32)
    inten = np.array([[0, 500, 50, 500, 500]], np.float32)
    keep, c = keep_mask(r, inten, np.array([A_MIN]), np.array([A_INC]), p)
    assert keep[0].tolist() == [False, False, False, True, False]
    assert (c["no_return"], c["range"], c["intensity"], c["kept"]) == (1, 2, 1, 1)


def test_mixed_pixel_between_foreground_and_background():
    # a wall at 5 m, then a pole edge: one return split between 5 m and 2 m lands at 3.4 m
    r = np.r_[np.full(20, 5.0), 3.4, np.full(20, 2.0), np.full(20, 2.0 + 0.001 * np.arange(20))][None]
    both = edge_mask(r, 0.05, 0.05, "both")[0]
    assert np.flatnonzero(both).tolist() == [20]
    either = edge_mask(r, 0.05, 0.05, "either")[0]
    assert np.flatnonzero(either).tolist() == [19, 20, 21]
    # a surface seen at moderate incidence has small, smooth range steps: nothing is flagged
    a = np.arange(200) * A_INC
    r_plane = (4.0 / np.cos(a - 0.5))[None]          # a plane, incidence 30..-18 deg
    assert not edge_mask(r_plane, 0.05, 0.05, "either").any()
    # a neighbour without a return is no jump
    r2 = np.r_[np.full(5, 5.0), np.nan, 5.0, np.nan, np.full(5, 5.0)][None]
    assert not edge_mask(r2, 0.05, 0.05, "either").any()


def test_self_hit_box_and_cylinder():
    cal = Calibration(np.array([0.0, 0.0, 0.5]), np.array([90.0, 0.0, 0.0]))  # scan plane = x-z plane
    # steps: 540 (a=0 -> body +x), 180 (a=-90 -> body -z, i.e. down), 900 (a=90 -> up)
    r = np.full((1, 1081), np.nan, np.float32)
    r[0, [540, 180, 900]] = [0.3, 1.0, 3.0]
    p = georef_params({"self_hit": {"shape": "box", "box_min_m": [-0.4, -0.4, -1.0], "box_max_m": [0.4, 0.4, 0.6]},
                       "edge_filter": {"enabled": False}})
    keep, c = keep_mask(r, None, np.array([A_MIN]), np.array([A_INC]), p, cal)
    # 540: (0.3, 0, 0.5) inside; 180: (0, 0, -0.5) inside; 900: (0, 0, 3.5) outside
    assert np.flatnonzero(keep[0]).tolist() == [900] and c["self_hit"] == 2
    pc = georef_params({"self_hit": {"shape": "cylinder", "radius_m": 0.2, "z_min_m": -1.0, "z_max_m": 1.0}})
    l = np.array([[0.3, 0.0, 0.5], [0.0, 0.1, -0.5], [0.1, 0.1, 2.0]])
    np.testing.assert_array_equal(self_hit_mask(l, pc), [False, True, False])
    assert not self_hit_mask(l, georef_params()).any()  # default: none
