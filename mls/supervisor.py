"""A small process supervisor (what `ros2 launch` would do, without launch_ros).

Starts child processes in order, prefixes their output with their name, reports each one's state,
and stops them in the given order on request: SIGINT first, then SIGTERM, then SIGKILL after
timeouts. A child that exits on its own is reported (and optionally restarted with back-off).
No rclpy here: children are separate processes.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, TextIO


@dataclass
class ChildSpec:
    name: str
    argv: list[str]
    env: dict[str, str] | None = None
    restart: bool = False
    ready_line: str | None = None        # wait for this text on stdout before starting the next
    ready_timeout_s: float = 30.0
    stop_timeout_s: float = 10.0


@dataclass
class Child:
    spec: ChildSpec
    proc: subprocess.Popen | None = None
    state: str = "waiting"
    restarts: int = 0
    lines: list[str] = field(default_factory=list)
    ready: threading.Event = field(default_factory=threading.Event)
    returncode: int | None = None


class SupervisorError(RuntimeError):
    pass


class Supervisor:
    def __init__(self, out: TextIO | None = None, keep_lines: int = 200,
                 on_line: Callable[[str, str], None] | None = None) -> None:
        self.out = out or sys.stdout
        self.children: list[Child] = []
        self.keep = keep_lines
        self.on_line = on_line
        self._lock = threading.Lock()
        self.stopping = False

    def _pump(self, child: Child, stream) -> None:
        for raw in iter(stream.readline, ""):
            line = raw.rstrip("\n")
            with self._lock:
                child.lines.append(line)
                del child.lines[:-self.keep]
                self.out.write(f"[{child.spec.name}] {line}\n")
                self.out.flush()
            if child.spec.ready_line and child.spec.ready_line in line:
                child.ready.set()
            if self.on_line is not None:
                self.on_line(child.spec.name, line)
        stream.close()

    def start(self, spec: ChildSpec) -> Child:
        child = Child(spec)
        self.children.append(child)
        self._spawn(child)
        if spec.ready_line:
            if not child.ready.wait(spec.ready_timeout_s):
                raise SupervisorError(f"{spec.name} did not become ready within {spec.ready_timeout_s:.0f} s")
        else:
            child.ready.set()
        return child

    def _spawn(self, child: Child) -> None:
        env = dict(os.environ)
        env.update(child.spec.env or {})
        env["PYTHONUNBUFFERED"] = "1"
        child.proc = subprocess.Popen(child.spec.argv, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, bufsize=1,
                                      start_new_session=True)
        child.state = "running"
        threading.Thread(target=self._pump, args=(child, child.proc.stdout), daemon=True).start()

    def poll(self) -> list[Child]:
        """Update states; restart children that asked for it. Returns children that exited."""
        exited = []
        for child in self.children:
            if child.proc is None or child.state in ("stopped", "exited", "failed"):
                continue
            rc = child.proc.poll()
            if rc is None:
                continue
            child.returncode = rc
            if child.spec.restart and not self.stopping:
                child.restarts += 1
                child.state = "restarting"
                time.sleep(min(5.0, 0.5 * 2 ** min(child.restarts, 4)))
                self._spawn(child)
                continue
            child.state = "exited" if rc == 0 else "failed"
            exited.append(child)
        return exited

    def status(self) -> list[tuple[str, str, int | None]]:
        return [(c.spec.name, c.state, c.proc.pid if c.proc else None) for c in self.children]

    def stop_all(self, order: list[str] | None = None) -> dict[str, int | None]:
        """Stop children (in ``order`` by name, else reverse start order); return exit codes."""
        self.stopping = True
        names = order or [c.spec.name for c in reversed(self.children)]
        by_name = {c.spec.name: c for c in self.children}
        codes: dict[str, int | None] = {}
        for name in names:
            child = by_name.get(name)
            if child is None or child.proc is None:
                continue
            codes[name] = self._stop_one(child)
        for child in self.children:  # anything not named
            if child.spec.name not in codes and child.proc is not None:
                codes[child.spec.name] = self._stop_one(child)
        return codes

    def _stop_one(self, child: Child) -> int | None:
        p = child.proc
        assert p is not None
        if p.poll() is None:
            for sig, wait in ((signal.SIGINT, child.spec.stop_timeout_s), (signal.SIGTERM, 5.0),
                              (signal.SIGKILL, 5.0)):
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    p.wait(timeout=wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        child.returncode = p.poll()
        child.state = "stopped"
        return child.returncode
