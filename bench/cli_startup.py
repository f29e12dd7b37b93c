"""Start-up time of the `coop` command: how long until a user sees help or an argument error.

    .venv/bin/python bench/cli_startup.py [--repeat 7]

Each case runs `python -m coopcli.cli.main ARGS` in a fresh subprocess (in an empty temp folder, so the
files named do not exist) `--repeat` times and reports the median and the minimum wall time and the median CPU time of the child
(user + system: on a loaded machine it moves less than the wall time). `python -c
pass` is shown for reference: it is the floor no command can beat on this machine. The target is
<= 0.3 s for `--help` and for a bad argument. Last line: one JSON object
{"startup_s": {"help": median, "bad_argument": median}}.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

TARGET_S = 0.3
CASES = {  # name -> (arguments after `python`, expected exit code); the first is the floor
    "python -c pass": (["-c", "pass"], 0),
    "help": (["-m", "coopcli.cli.main", "--help"], 0),
    "simulate --help": (["-m", "coopcli.cli.main", "simulate", "--help"], 0),
    "bad_argument": (["-m", "coopcli.cli.main", "simulate", "--map", "missing.json", "-o", "x.sqlite"], 2),
    "unknown planner": (["-m", "coopcli.cli.main", "render", "--map", "missing.json", "--planner", "bogus",
                         "-o", "x.gif"], 2),
}
JSON_CASES = ("help", "bad_argument")


def time_case(args: list[str], expected_rc: int, cwd: str) -> tuple[float, float]:
    """(wall, CPU) time [s] of one `python ARGS` subprocess; fails when the exit code is not the expected
    one. CPU time (user + system of the child) depends less on how loaded the machine is."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != expected_rc:
        raise SystemExit(f"`python {' '.join(args)}` exited {done.returncode} (expected {expected_rc}):\n{done.stderr}")
    return elapsed, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs per case (default 7)")
    a = ap.parse_args()
    if a.repeat < 1:
        raise SystemExit("--repeat must be >= 1")
    import coopcli

    print(f"coopcli from {os.path.dirname(coopcli.__file__)}; python {sys.version.split()[0]}; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {a.repeat} runs per case")
    results: dict[str, tuple[float, float, float]] = {}
    with tempfile.TemporaryDirectory() as cwd:
        for name, (args, rc) in CASES.items():
            runs = [time_case(args, rc, cwd) for _ in range(a.repeat)]
            wall = [w for w, _ in runs]
            results[name] = (statistics.median(wall), min(wall), statistics.median(c for _, c in runs))
    width = max(map(len, CASES))
    header = f"{'case':<{width}}  median [s]  min [s]  CPU median [s]  target"
    print(header)
    print("-" * len(header))
    for name, (med, lo, cpu) in results.items():
        target = ("met" if med <= TARGET_S else "MISSED") if name in JSON_CASES else ""
        print(f"{name:<{width}}  {med:10.3f}  {lo:7.3f}  {cpu:14.3f}  {target}")
    print("-" * len(header))
    print(f"target: --help and a bad argument in <= {TARGET_S} s (median)")
    print(json.dumps({"startup_s": {k: round(results[k][0], 3) for k in JSON_CASES}}))


if __name__ == "__main__":
    main()
