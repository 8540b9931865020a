"""The mls command: every subcommand loads and teaches with --help; user errors are one line."""
import subprocess
import sys

import pytest

from mls.cli import COMMANDS, build_parser


def _mls(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "mls", *args], capture_output=True, text=True, timeout=timeout)


def test_every_listed_command_builds():
    parser = build_parser()
    names = {a.dest for a in parser._actions if getattr(a, "choices", None)}
    assert names  # the subparsers action exists
    sub = next(a for a in parser._actions if getattr(a, "choices", None))
    assert set(sub.choices) == {name for name, _ in COMMANDS}


@pytest.mark.parametrize("name", [n for n, _ in COMMANDS])
def test_help_explains_and_gives_an_example(name):
    r = _mls(name, "--help")
    assert r.returncode == 0, r.stderr
    assert "example" in r.stdout.lower(), f"mls {name} --help has no example"


@pytest.mark.parametrize("args, needle", [
    (["process", "/nonexistent/bag", "-o", "/tmp/x"], "no such bag"),
    (["replay", "/nonexistent/bag"], "no such bag"),
    (["bag", "info", "/nonexistent/bag"], "no such bag"),
    (["simulate", "/nonexistent/scenario.yaml", "-o", "/tmp/never"], "not found"),
])
def test_user_errors_are_one_line_without_traceback(args, needle):
    r = _mls(*args)
    assert r.returncode == 2
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
