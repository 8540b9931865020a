"""Helpers for the driver node tests: every node, emulator and recorder is a separate process on a
private ROS_DOMAIN_ID (MLS_TEST_DOMAIN_BASE + an offset in 10..19), outputs go to files (no pipe
can fill up and block a process), and the recorder's bag is the test's view of the graph."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def ros_env(domain_offset: int) -> dict:
    assert 10 <= domain_offset <= 19
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(int(os.environ["MLS_TEST_DOMAIN_BASE"]) + domain_offset)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Proc:
    """A child process whose stdout/stderr go to files in ``folder``."""

    def __init__(self, name: str, args: list[str], env: dict, folder: Path) -> None:
        self.name = name
        self.out_path, self.err_path = folder / f"{name}.out", folder / f"{name}.err"
        self.out, self.err = open(self.out_path, "w"), open(self.err_path, "w")
        self.p = subprocess.Popen([sys.executable, *args], env=env, cwd=ROOT, stdout=self.out, stderr=self.err,
                                  stdin=subprocess.DEVNULL)

    def text(self) -> tuple[str, str]:
        return self.out_path.read_text(), self.err_path.read_text()

    def wait_output(self, needle: str, timeout_s: float = 20.0) -> bool:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            o, e = self.text()
            if needle in o or needle in e:
                return True
            if self.p.poll() is not None:
                return False
            time.sleep(0.05)
        return False

    def alive(self) -> bool:
        return self.p.poll() is None

    def stop(self, sig=signal.SIGINT, timeout_s: float = 15.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(sig)
        try:
            rc = self.p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.p.kill()
            rc = self.p.wait(timeout=5)
        self.out.close()
        self.err.close()
        return rc

    def kill(self) -> None:
        self.stop(signal.SIGKILL, timeout_s=5)


@pytest.fixture
def procs(tmp_path):
    """Factory of :class:`Proc`; anything still running at the end is killed."""
    started: list[Proc] = []

    def start(name: str, *args: str, env: dict) -> Proc:
        pr = Proc(name, list(args), env, tmp_path)
        started.append(pr)
        return pr

    yield start
    for pr in started:
        if pr.alive():
            pr.kill()


def recorder(start, out: Path, topics: list[str], env: dict) -> Proc:
    """`mls record` of ``topics``, returned once it is recording."""
    rec = start("recorder", "-m", "mls", "record", "-o", str(out), *topics, "--min-free-mb", "1", env=env)
    assert rec.wait_output("recording to", 30), rec.text()
    return rec


def diag_statuses(bag_messages, name: str, device: str | None = None):
    """(receive ns, level, message, {key: value}) of the DiagnosticStatus called ``name`` (and, if
    given, whose 'device' value is ``device``: a concurrent run of the suite on the same domain
    must not be taken for ours)."""
    out = []
    for topic, t, m in bag_messages:
        if not topic.endswith("/diagnostics"):
            continue
        for s in m.status:
            values = {kv.key: kv.value for kv in s.values}
            if s.name == name and (device is None or values.get("device") == device):
                out.append((t, int(s.level), s.message, values))
    return out


def assert_clean_exit(pr: Proc, rc: int) -> None:
    out, err = pr.text()
    assert rc == 0, f"{pr.name} exit {rc}\n{err[-3000:]}"
    for bad in ("Traceback", "terminate called", "Exception"):
        assert bad not in err, f"{pr.name} stderr:\n{err[-3000:]}"


def isolate(topics: list[str]) -> tuple[str, list[str]]:
    """(prefix, rcl remap arguments) moving every topic to ``/t<pid>_<n>/...``: someone else running
    the suite at the same time gets the same ROS_DOMAIN_ID, and his nodes publish the same topics."""
    isolate.n = getattr(isolate, "n", 0) + 1
    prefix = f"/t{os.getpid()}_{isolate.n}"
    args = []
    for t in topics:
        args += ["-r", f"{t}:={prefix}{t}"]
    return prefix, args


def by_topic(bag_messages, prefix: str, topics: list[str]) -> dict:
    """{contract topic: [(receive ns, msg), ...]} of a bag recorded under ``prefix``."""
    out = {t: [] for t in topics}
    for topic, t, m in bag_messages:
        if topic.startswith(prefix) and topic[len(prefix):] in out:
            out[topic[len(prefix):]].append((t, m))
    return out


class Kit:
    ros_env = staticmethod(ros_env)
    isolate = staticmethod(isolate)
    by_topic = staticmethod(by_topic)
    recorder = staticmethod(recorder)
    diag_statuses = staticmethod(diag_statuses)
    assert_clean_exit = staticmethod(assert_clean_exit)


@pytest.fixture
def kit():
    return Kit
