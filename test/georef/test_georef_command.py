"""`mls georef` (the module the CLI loads): a simulated bag on its truth and on a trajectory.csv."""
import argparse
import json

import laspy
import numpy as np
import pytest

pytest.importorskip("mls_sim.simulate")


def _args(**kw):
    from mls_georef import command

    p = argparse.ArgumentParser()
    command.add_arguments(p)
    argv = [str(kw.pop("bag")), "-o", str(kw.pop("out"))]
    for k, v in kw.items():
        argv += [f"--{k.replace('_', '-')}"] + ([] if v is True else [str(v)])
    return p.parse_args(argv + ["--quiet"])


def test_truth_and_csv_trajectory(tmp_path, capsys):
    from mls_georef import command
    from mls_sim.scenario import load_scenario
    from mls_sim.simulate import simulate

    doc = load_scenario().data
    doc["walk"]["legs"] = [{"kind": "stand", "duration_s": 0.5}, {"kind": "straight", "length_m": 3.0}]
    doc["duration_s"] = 3.0
    simulate(doc, tmp_path / "bag", seed=3, truth_points=True, progress=False)
    assert command.run(_args(bag=tmp_path / "bag", out=tmp_path / "a", truth=True, crs="utm")) == 0
    out = capsys.readouterr().out
    assert "EPSG:326" in out and "vs /truth/points" in out
    s = json.loads((tmp_path / "a" / "georef.json").read_text())
    assert s["truth_points"]["error_3d_m"]["rms"] < 0.01 and s["epsg"] // 100 == 326
    # the true trajectory written as trajectory.csv and read back gives the same cloud (to CSV rounding)
    from mls.bags import open_bag
    from mls.inputs import resolve_origin, resolve_system
    from mls_georef.offline import truth_trajectory_from_bag

    with open_bag(tmp_path / "bag") as bag:
        system, _ = resolve_system(None, bag)
        origin, _ = resolve_origin(system, bag)
        truth_trajectory_from_bag(bag, origin).write_csv(tmp_path / "trajectory.csv")
    assert command.run(_args(bag=tmp_path / "bag", out=tmp_path / "b", trajectory=tmp_path / "trajectory.csv",
                             no_png=True)) == 0
    la, lb = laspy.read(tmp_path / "a" / "cloud.las"), laspy.read(tmp_path / "b" / "cloud.las")
    assert len(la.x) == len(lb.x) > 10_000
    sb = json.loads((tmp_path / "b" / "georef.json").read_text())
    assert sb["truth_points"]["error_3d_m"]["rms"] < 0.01
    assert sb["inputs"]["trajectory"].endswith("trajectory.csv")
    assert np.allclose(la.gps_time, lb.gps_time)


def test_truth_flag_without_truth_is_a_named_error(tmp_path):
    from mls import contract
    from mls import messages as M
    from mls.bags import BagWriter
    from mls_georef import command

    sysyaml = "gnss: {antenna_lever_arm_m: [0, 0, 0.5], baseline_body_m: [0, 0.9, 0]}\n" \
              "map: {origin: {lat_deg: 47.0, lon_deg: 8.0, h_m: 400.0}}\n"
    cal = (tmp_path / "c.yaml")
    from mls_georef.calibration import default_calibration_path
    cal.write_text(default_calibration_path().read_text())
    with BagWriter(tmp_path / "bag", custom_data={contract.META_SYSTEM: sysyaml}) as bag:
        bag.add_topic(contract.SCAN)
        bag.write("/scan", 10**18, M.laser_scan(10**18, np.full(1081, 5.0, np.float32)))
    with pytest.raises(command.GeorefCommandError, match="truth/odometry"):
        command.run(_args(bag=tmp_path / "bag", out=tmp_path / "o", truth=True, calibration=cal))


def test_help_teaches_inputs_outputs_units_example():
    from mls_georef import command

    doc = command.__doc__
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    command.add_arguments(p)
    text = p.format_help()
    for needle in ("--trajectory", "--truth", "cloud.las", "sigma [m]", "Example:", "--crs"):
        assert needle in text
