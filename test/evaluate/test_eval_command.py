"""`mls evaluate` end to end: a UTM-sized LAS cloud on a known box, outputs, errors, help."""
import argparse
import json

import laspy
import numpy as np
import pytest

from eval_synth import box_mesh
from mls.errors import MlsError
from mls_georef.evaluate import command
from mls_georef.evaluate.io import CC_SF_NAME, write_ply
from test_eval_c2m import UTM, box_points


def parser():
    doc = command.__doc__.strip()
    p = argparse.ArgumentParser(prog="mls evaluate", description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    command.add_arguments(p)
    return p


def write_las(path, xyz, rng_m):
    h = laspy.LasHeader(point_format=6, version="1.4")
    h.offsets, h.scales = UTM, [1e-6, 1e-6, 1e-6]
    h.add_extra_dim(laspy.ExtraBytesParams(name="range", type=np.float32))
    las = laspy.LasData(h, points=laspy.ScaleAwarePointRecord.zeros(len(xyz), header=h))
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.range = rng_m.astype(np.float32)
    las.write(path)


@pytest.fixture()
def box_case(tmp_path):
    V, F = box_mesh()
    rng = np.random.default_rng(21)
    P, d = box_points(rng, 8000)
    P[:40] = np.column_stack([rng.uniform(1, 19, 40), rng.uniform(1, 9, 40), np.full(40, 9.0)])  # "vegetation":
    d[:40] = np.nan                                                                                # 1 m above the roof
    write_ply(tmp_path / "mesh.ply", V + UTM, faces=F)
    rng_m = np.linalg.norm(P - [10, -5, 1.5], axis=1)
    write_las(tmp_path / "cloud.las", P + UTM, rng_m)
    return tmp_path, P, d, rng_m


def test_evaluate_command_end_to_end(box_case, capsys):
    tmp, P, d_true, rng_m = box_case
    args = parser().parse_args([str(tmp / "cloud.las"), "--reference", str(tmp / "mesh.ply"), "-o", str(tmp / "out"),
                                "--clip", "0.05", "--region", f"south={UTM[0] - 1},{UTM[1] - 1},{UTM[0] + 21},{UTM[1] + 0.5}",
                                "--range-bins", "0,10,20,40"])
    assert command.run(args) == 0
    rep = json.loads((tmp / "out" / "report.json").read_text())
    ok = np.isfinite(d_true)
    c = rep["clipped"]
    assert c["count"] == ok.sum() and c["beyond"]["count"] == 40 and c["beyond"]["above_count"] == 40
    assert c["mean_m"] == pytest.approx(d_true[ok].mean(), abs=1e-5)
    assert c["median_m"] == pytest.approx(np.median(d_true[ok]), abs=1e-5)
    assert c["rms_m"] == pytest.approx(np.sqrt(np.mean(d_true[ok] ** 2)), abs=1e-5)
    # top level: unclipped, the 40 points 1 m above the roof included
    assert rep["count"] == len(P)
    assert rep["rms_m"] == pytest.approx(np.sqrt((np.sum(d_true[ok] ** 2) + 40 * 1.0) / len(P)), abs=1e-5)
    assert set(("count", "mean_m", "median_m", "std_m", "rms_m")) <= set(rep)
    south = P[:, 1] < 0.5
    assert rep["regions"]["south"]["clipped"]["count"] == (south & ok).sum()
    assert [b["all"]["count"] for b in rep["range_bins"]] == [int(((rng_m >= a) & (rng_m < b)).sum())
                                                              for a, b in [(0, 10), (10, 20), (20, 40)]]
    out = laspy.read(tmp / "out" / "cloud_c2m.las")
    sf = np.asarray(out[CC_SF_NAME])
    assert np.abs(sf[ok] - d_true[ok]).max() < 2e-6                   # LAS quantisation 1e-6 m
    assert (tmp / "out" / "histogram.png").stat().st_size > 1000 and (tmp / "out" / "planview.png").stat().st_size > 1000
    assert "points: mean" in capsys.readouterr().out


def test_bad_inputs_are_one_line_named_errors(box_case):
    tmp, *_ = box_case
    p = parser()
    cases = [[str(tmp / "nope.las"), "--reference", str(tmp / "mesh.ply")],
             [str(tmp / "cloud.las"), "--reference", str(tmp / "nope.ply")],
             [str(tmp / "cloud.las"), "--reference", str(tmp / "mesh.ply"), "--clip", "-1"],
             [str(tmp / "cloud.las"), "--reference", str(tmp / "mesh.ply"), "--region", "1,2,3"],
             [str(tmp / "cloud.las"), "--reference", str(tmp / "mesh.ply"), "--two-pass"],
             [str(tmp / "cloud.las"), "--reference", str(tmp / "mesh.ply"), "--control", str(tmp / "none.csv")]]
    for argv in cases:
        with pytest.raises(MlsError) as ei:
            command.run(p.parse_args(argv + ["-o", str(tmp / "o")]))
        assert "\n" not in str(ei.value) and str(ei.value)


def test_help_teaches_inputs_outputs_units_and_examples():
    text = parser().format_help()
    for word in ("Inputs", "Outputs", "metres", "report.json", "scalar_C2M_signed_distances", "Examples",
                 "mls evaluate", "--two-pass", "RMS/sqrt(2)"):
        assert word in text
    assert command.__doc__.strip().splitlines()[0].endswith(".")
