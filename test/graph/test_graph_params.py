"""Node start-up: a bad parameter file is one clear error naming the key; the georef node re-reads
its calibration on request without a restart."""
import os
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _env(offset):
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(int(os.environ["MLS_TEST_DOMAIN_BASE"]) + offset)
    return env


@pytest.mark.parametrize("body, needle", [
    ("fusion:\n  ros__parameters:\n    reorder_hold_ss: 1.0\n", "unknown parameter 'reorder_hold_ss'"),
    ("fusion:\n  ros__parameters:\n    reorder_hold_s: 1\n", "must be a float: write 1.0"),
])
def test_bad_parameter_file_is_one_line(tmp_path, body, needle):
    f = tmp_path / "p.yaml"
    f.write_text(body)
    r = subprocess.run([sys.executable, "-m", "mls_fusion.node", "--ros-args", "--params-file", str(f)],
                       env=_env(5), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert needle in r.stderr and "Traceback" not in r.stderr


def test_georef_reloads_its_calibration_without_restart(tmp_path):
    import rclpy
    from std_srvs.srv import Trigger

    from mls.ros.runtime import subscribe, wait_for
    from mls import contract

    cal = tmp_path / "cal.yaml"
    text = open(os.path.join(ROOT, "config", "calibration.yaml")).read()
    cal.write_text(text)
    env = _env(6)
    proc = subprocess.Popen([sys.executable, "-m", "mls_georef.node", "--ros-args", "-p",
                             f"calibration_file:={cal}"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("reload_test", context=ctx)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    lasers = []
    subscribe(node, contract.TF_STATIC, lambda m: lasers.extend(t for t in m.transforms if t.child_frame_id == "laser"),
              reliable=True)
    try:
        spin = lambda: ex.spin_once(timeout_sec=0.05)  # noqa: E731
        assert wait_for(lambda: len(lasers) >= 1, 30, spin), "no static laser transform"
        assert abs(lasers[-1].transform.translation.x - 0.2563) < 1e-9
        cal.write_text(text.replace("0.2563", "0.3000"))
        client = node.create_client(Trigger, "/georef/reload_calibration")
        assert client.wait_for_service(timeout_sec=20)
        fut = client.call_async(Trigger.Request())
        assert wait_for(fut.done, 20, spin)
        assert fut.result().success, fut.result().message
        assert wait_for(lambda: abs(lasers[-1].transform.translation.x - 0.3) < 1e-9, 20, spin)
        cal.write_text("mls_calibration: {version: 1}\n")   # a broken file keeps the old calibration
        fut = client.call_async(Trigger.Request())
        assert wait_for(fut.done, 20, spin)
        assert not fut.result().success and "lever_arm_m" in fut.result().message
    finally:
        proc.send_signal(2)
        out, err = proc.communicate(timeout=30)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, err
    assert "terminate called" not in err
