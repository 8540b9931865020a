"""Driver node parameters: config/nodes.yaml in step with the declarations; a bad parameter file or
value is one clear line naming the key (exit 2, no traceback); a node without its device stops
cleanly on SIGINT."""
from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from mls.ros.params import ParameterError, check_params_file
from mls_driver.bridge.node import PARAMS as BRIDGE
from mls_driver.gnss.node import PARAMS as GNSS
from mls_driver.hokuyo.node import PARAMS as HOKUYO

NODES = {"bridge": BRIDGE, "hokuyo": HOKUYO, "gnss": GNSS}


def test_nodes_yaml_declares_every_parameter_with_its_default():
    path = Path(__file__).resolve().parents[3] / "config" / "nodes.yaml"
    doc = yaml.safe_load(path.read_text())
    for name, params in NODES.items():
        check_params_file(path, name, params)           # raises on an unknown key or a wrong type
        section = doc[name]["ros__parameters"]
        assert set(section) == {"system_config"} | {p.name for p in params}, name
        for p in params:
            assert section[p.name] == p.default, (name, p.name)


def test_unknown_key_and_wrong_type_are_caught_before_rcl(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("hokuyo:\n  ros__parameters:\n    ip_adress: 10.0.0.1\n")
    with pytest.raises(ParameterError, match="unknown parameter 'ip_adress' for node 'hokuyo'"):
        check_params_file(bad, "hokuyo", HOKUYO)
    bad.write_text("hokuyo:\n  ros__parameters:\n    cluster: 2.0\n")
    with pytest.raises(ParameterError, match="'hokuyo.cluster' must be int"):
        check_params_file(bad, "hokuyo", HOKUYO)
    bad.write_text("gnss:\n  ros__parameters:\n    read_timeout_s: 1\n")
    with pytest.raises(ParameterError, match="'gnss.read_timeout_s' must be a float: write 1.0"):
        check_params_file(bad, "gnss", GNSS)


def _run(args, env, timeout=30):
    return subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.ros
def test_bad_parameter_file_and_bad_value_exit_2_with_one_line(tmp_path, kit):
    env = kit.ros_env(12)
    bad = tmp_path / "bad.yaml"
    bad.write_text("hokuyo:\n  ros__parameters:\n    ip_adress: 10.0.0.1\n")
    r = _run(["-m", "mls_driver.hokuyo.node", "--ros-args", "--params-file", str(bad)], env)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "ip_adress" in lines[0] and str(bad) in lines[0], r.stderr
    r = _run(["-m", "mls_driver.hokuyo.node", "--ros-args", "-p", "cluster:=0"], env)
    assert r.returncode == 2 and "cluster 0 out of 1..99" in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = _run(["-m", "mls_driver.gnss.node", "--ros-args", "-p", "format:=rtcm"], env)
    assert r.returncode == 2 and "format 'rtcm'" in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.ros
def test_node_without_its_device_keeps_running_and_stops_cleanly_on_sigint(tmp_path, kit, procs):
    env = kit.ros_env(13)
    with socket.socket() as s:           # a port nobody listens on: connection refused
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    hok = procs("hokuyo_node", "-m", "mls_driver.hokuyo.node", "--ros-args", "-p", "ip_address:=127.0.0.1",
                "-p", f"ip_port:={port}", env=env)
    bridge = procs("bridge_node", "-m", "mls_driver.bridge.node", "--ros-args", "-p",
                   f"port:={tmp_path / 'no_such_tty'}", env=env)
    assert hok.wait_output("hokuyo 127.0.0.1", 30) and bridge.wait_output("bridge on", 30)
    time.sleep(1.5)
    assert hok.alive() and bridge.alive()
    t0 = time.monotonic()
    for pr in (hok, bridge):
        kit.assert_clean_exit(pr, pr.stop(signal.SIGINT))
    assert time.monotonic() - t0 < 8.0
