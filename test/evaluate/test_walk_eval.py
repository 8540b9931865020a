"""On a simulated walk: `mls evaluate` of the `mls process` cloud against the scene reproduces the
accuracy figures `mls process` reports (issue 7), and the georef targets hold (issue 5)."""
import argparse
import json

import numpy as np
import pytest

pytest.importorskip("mls_sim.simulate")
pytest.importorskip("mls_fusion.offline")

from mls.process import process  # noqa: E402
from mls_georef.evaluate import command  # noqa: E402
from mls_sim.scenario import default_scenario_path  # noqa: E402
from mls_sim.simulate import simulate  # noqa: E402

# LAS stores map coordinates with a 0.1 mm scale: on the axis-aligned surfaces of the scene the
# distances are quantised to 0.1 mm steps (the median lands on a step, the mean and RMS average
# the rounding out); `mls process` evaluates a fixed random subset of at most 200,000 points in
# float64 (the sampling error of its mean and RMS is ~0.01 mm here).
AGREE_M = 1e-4


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("walk_eval")
    tiny = default_scenario_path().parent / "tiny.yaml"
    simulate(tiny, tmp / "bag", progress=False)
    rep = process(tmp / "bag", tmp / "proc", progress=False)
    p = argparse.ArgumentParser()
    command.add_arguments(p)
    args = p.parse_args([str(tmp / "proc" / "cloud.las"), "--reference", str(tmp / "bag"), "--reference-kind",
                         "scene", "-o", str(tmp / "eval"), "--no-figures"])
    assert command.run(args) == 0
    ev = json.loads((tmp / "eval" / "report.json").read_text())
    return rep, ev


@pytest.mark.slow
def test_evaluate_reproduces_the_process_report(walk):
    rep, ev = walk
    sc = rep["cloud_vs_scene"]
    assert rep["trajectory"] == "smoothed"
    assert ev["count"] == rep["cloud"]["points"] == sc["evaluated_of"]       # every point has the scene near
    assert ev["no_reference_count"] == 0
    for key in ("mean_m", "median_m", "rms_m"):
        assert ev[key] == pytest.approx(sc[key], abs=AGREE_M), key
    # per surface kind too (the scene mesh's faces carry the kind of their surface)
    for kind in ("facade", "gable", "ground"):
        a, b = ev["surface_kinds"][kind]["all"], sc["by_kind"][kind]
        assert a["count"] > 1000 and b["points"] > 600
        assert a["rms_m"] == pytest.approx(b["rms_m"], abs=AGREE_M), kind
        assert a["mean_m"] == pytest.approx(b["mean_m"], abs=AGREE_M), kind
    # the evaluation is not a copy of the process figures: they come from different code
    # (exact closest point on the triangle mesh vs the simulator's analytic primitives) and points
    assert ev["rms_m"] != sc["rms_m"]


@pytest.mark.slow
def test_georef_targets_on_the_walk(walk):
    """RMS <= 1.5 cm against the true surfaces with the smoothed trajectory, overall, on the facades
    along the path (normals across the walking direction) and on the gables across it."""
    _, ev = walk
    assert 0.0 < ev["rms_m"] <= 0.015
    kinds = ev["surface_kinds"]
    assert kinds["facade"]["all"]["rms_m"] <= 0.015
    assert kinds["gable"]["all"]["rms_m"] <= 0.015
    assert kinds["ground"]["all"]["rms_m"] <= 0.015
    # no systematic offset either: the mean is far below the RMS
    assert abs(ev["mean_m"]) < 0.2 * ev["rms_m"]
    print({k: round(v["all"]["rms_m"] * 1e3, 2) for k, v in kinds.items()}, "mm")
