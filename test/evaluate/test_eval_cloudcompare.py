"""Optional cross-check with CloudCompare's command-line C2M (Debian package ``cloudcompare``), run
headless with QT_QPA_PLATFORM=offscreen and the same explicit global shift on both inputs (the
UTM trap of shared/research/evaluation.md §3.3). Skipped when CloudCompare is not installed."""
import os
import shutil
import subprocess

import numpy as np
import pytest

from eval_synth import box_mesh
from mls_georef.evaluate.c2m import c2m
from mls_georef.evaluate.io import CC_SF_NAME, read_cloud, write_ply
from test_eval_c2m import UTM, box_points

CC = shutil.which("CloudCompare")
pytestmark = pytest.mark.skipif(CC is None, reason="CloudCompare is not installed (apt-get install cloudcompare); "
                                                   "the C2M cross-check needs its command line")


def test_distances_agree_with_cloudcompare_c2m(tmp_path):
    V, F = box_mesh()
    rng = np.random.default_rng(13)
    P, d_true = box_points(rng, 20000)
    write_ply(tmp_path / "cloud.ply", P + UTM)
    write_ply(tmp_path / "mesh.ply", V + UTM, faces=F)
    shift = [str(-x) for x in UTM]
    cmd = [CC, "-SILENT", "-NO_TIMESTAMP", "-AUTO_SAVE", "OFF", "-C_EXPORT_FMT", "PLY", "-PLY_EXPORT_FMT", "BINARY_LE",
           "-O", "-GLOBAL_SHIFT", *shift, str(tmp_path / "cloud.ply"),
           "-O", "-GLOBAL_SHIFT", *shift, str(tmp_path / "mesh.ply"),
           "-C2M_DIST", "-SAVE_CLOUDS", "FILE", str(tmp_path / "cc.ply")]
    run = subprocess.run(cmd, env={**os.environ, "QT_QPA_PLATFORM": "offscreen"}, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    cc = read_cloud(tmp_path / "cc.ply")
    assert np.abs(cc.xyz - (P + UTM)).max() < 1e-5                 # point order kept, shift restored
    d_cc = cc.fields["scalar_" + CC_SF_NAME].astype(np.float64)
    ours = c2m(P + UTM, V + UTM, F, sign="triangle").distance_m
    clear = np.abs(ours) > 1e-6                                      # the sign of |d| ~ 0 is arbitrary
    assert np.abs(d_cc[clear] - ours[clear]).max() < 1e-5            # 0.01 mm
    assert np.abs(np.abs(d_cc) - np.abs(ours)).max() < 1e-5
    assert abs(d_cc.mean() - d_true.mean()) < 1e-5
