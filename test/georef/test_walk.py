"""End to end on the simulated walk: simulator -> fusion (smoothed) -> georef, against the truth."""
import numpy as np
import pytest

pytest.importorskip("mls_sim.simulate")
pytest.importorskip("mls_fusion.offline")


@pytest.mark.slow
def test_smoothed_walk_cloud_against_true_surfaces_and_sigma(tmp_path):
    """The issue's figures on the default walk (cropped to 45 s: 20 s standing, then walking):
    points against the true surfaces RMS ≤ 1.5 cm overall and on facades along the path and
    gables across it alike, and RMS(true 3-D error)/RMS(sigma) in [0.8, 1.25] overall and per
    range bin (the calibration term of sigma excluded: the simulated calibration is exact)."""
    from mls.bags import open_bag
    from mls_fusion.offline import run_bag
    from mls_georef.offline import (georeference_bag, resolve_calibration, scene_distance_summary, scene_from_bag,
                                    truth_summary)
    from mls_sim.simulate import simulate

    simulate(None, tmp_path / "walk", duration_s=45.0, seed=4, truth_points=True, progress=False)
    bag = open_bag(tmp_path / "walk")
    res = run_bag(bag, progress=False)
    assert res.smoothed
    cal, _ = resolve_calibration(None, None, bag)
    cloud = georeference_bag(bag, res.trajectory, cal, progress=False)
    summ = scene_distance_summary(cloud, scene_from_bag(bag), max_points=300_000)
    assert summ["rms_m"] <= 0.015
    for kind in ("facade", "gable", "ground"):
        assert summ["by_kind"][kind]["rms_m"] <= 0.015, (kind, summ["by_kind"][kind])
    ts = truth_summary(cloud)
    assert ts["calibration_is_truth"] is True and ts["sigma_check"] == "sigma_consistency_without_calibration"
    cons = ts[ts["sigma_check"]]
    assert 0.8 <= cons["ratio"] <= 1.25, cons
    assert len(cons["bins"]) >= 3
    for b in cons["bins"]:
        if b["points"] >= 5000:
            assert 0.8 <= b["ratio"] <= 1.25, b
    # the full sigma (with the calibration's own uncertainty) can only be larger
    assert ts["sigma_consistency"]["rms_sigma_m"] > cons["rms_sigma_m"]
    print(summ["rms_m"], cons["ratio"], [b["ratio"] for b in cons["bins"]])
