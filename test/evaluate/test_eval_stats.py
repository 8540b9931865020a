"""Statistics against the standard library and hand-counted values."""
import statistics

import numpy as np
import pytest

from mls_georef.evaluate.stats import (Region, StatsError, by_range, by_regions, clipped, parse_bins,
                                       summary)


def test_summary_matches_statistics_module():
    rng = np.random.default_rng(0)
    d = rng.normal(0.002, 0.004, 999)
    s = summary(np.concatenate([d, [np.nan]]))
    lst = d.tolist()
    med = statistics.median(lst)
    assert s["count"] == 999
    assert s["mean_m"] == pytest.approx(statistics.fmean(lst), abs=1e-15)
    assert s["median_m"] == pytest.approx(med, abs=1e-15)
    assert s["std_m"] == pytest.approx(statistics.pstdev(lst), rel=1e-12)
    assert s["rms_m"] == pytest.approx(statistics.fmean(x * x for x in lst) ** 0.5, rel=1e-12)
    assert s["mad_m"] == pytest.approx(statistics.median(abs(x - med) for x in lst), abs=1e-15)
    assert s["nmad_m"] == pytest.approx(1.4826 * s["mad_m"])
    q = statistics.quantiles(lst, n=4, method="inclusive")
    assert s["percentiles_m"]["p25"] == pytest.approx(q[0]) and s["percentiles_m"]["p75"] == pytest.approx(q[2])
    assert summary(np.array([np.nan]))["count"] == 0 and summary(np.array([]))["mean_m"] is None


def test_clipped_counts_the_points_beyond_each_side():
    d = np.array([0.001, -0.002, 0.003, 0.2, 0.3, -0.25, np.nan])
    c = clipped(d, 0.05)
    assert c["count"] == 3 and c["mean_m"] == pytest.approx(0.002 / 3)
    assert c["beyond"]["count"] == 3 and c["beyond"]["above_count"] == 2 and c["beyond"]["below_count"] == 1
    assert c["beyond"]["fraction"] == pytest.approx(0.5)
    with pytest.raises(StatsError):
        clipped(d, -1.0)


def test_regions_and_range_bins():
    xyz = np.array([[1.0, 1, 0], [2, 2, 5], [8, 8, 0], [9, 9, 1]])
    d = np.array([0.01, 0.03, -0.02, 0.5])
    regs = [Region.parse("a=0,0,5,5"), Region.parse("3,3,0,10,10,0.5", 1)]
    out = by_regions(d, xyz, regs, clip_m=0.1)
    assert out["a"]["all"]["count"] == 2 and out["a"]["all"]["mean_m"] == pytest.approx(0.02)
    assert out["region2"]["all"]["count"] == 1 and out["region2"]["all"]["mean_m"] == pytest.approx(-0.02)
    bins = by_range(d, np.array([1.0, 6.0, 6.5, 25.0]), parse_bins("0,5,10,20"), clip_m=0.1)
    assert [b["all"]["count"] for b in bins] == [1, 2, 0]
    assert bins[1]["all"]["mean_m"] == pytest.approx(0.005)
    for bad in ("a=1,2,3", "a=5,0,1,1", "x=a,b,c,d"):
        with pytest.raises(StatsError):
            Region.parse(bad)
    with pytest.raises(StatsError):
        parse_bins("5,1")
