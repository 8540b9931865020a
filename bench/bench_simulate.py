"""Benchmark of `mls simulate`: seconds of compute per simulated minute, whole command included.

Runs the command in a fresh interpreter (imports, scenario, ray casting, bag writing: everything a
user waits for) on the default scenario for DURATION seconds of data (default 60), and prints the
wall time, the CPU time of that process (user + system, what one core spends; robust to other load
on the machine), both scaled to one simulated minute, and their ratio to the 10 s budget.

    .venv/bin/python bench/bench_simulate.py [DURATION_S] [--truth-points|--no-truth-points]
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BUDGET_S_PER_MIN = 10.0


def main() -> int:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    flags = [a for a in sys.argv[1:] if a == "--no-truth-points"]
    duration = float(args[0]) if args else 60.0
    repo = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bag"
        cmd = [sys.executable, "-m", "mls", "simulate", "-o", str(out), "--duration", str(duration), "--quiet", *flags]
        # warm-up (numba's on-disk cache of the ray-cast kernel, OS file cache)
        subprocess.run(cmd[:3] + ["-o", str(Path(tmp) / "warm"), "--duration", "1", "--quiet"], cwd=repo,
                       check=True, capture_output=True)
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.monotonic()
        proc = subprocess.run(cmd, cwd=repo, capture_output=True, text=True)
        wall = time.monotonic() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        print(proc.stdout.rstrip())
    scale = 60.0 / duration
    print(f"\nsimulated {duration:.0f} s of data: wall {wall:.2f} s, CPU {cpu:.2f} s (load average {os.getloadavg()[0]:.1f})")
    print(f"per simulated minute: wall {wall * scale:.2f} s, CPU {cpu * scale:.2f} s; "
          f"budget {BUDGET_S_PER_MIN:.0f} s: ratio wall {wall * scale / BUDGET_S_PER_MIN:.2f}, "
          f"CPU {cpu * scale / BUDGET_S_PER_MIN:.2f} (<= 1 meets it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
