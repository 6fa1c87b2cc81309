"""Free-running SIL, repeated (issue 11's flight figure): how often the node graph flies the mission in real time.

    python -m benchmarks.bench_sil_runs [--quick] [--runs N] [--scenario lab seed_5m] [--lockstep]
                                        [--domain N] [--keep DIR]
                                        [--rclpy NODE[,NODE...] [--rclpy-setup SCRIPT ...] [--rclpy-python PY]]

Each run is ``quadsafe sil SCENARIO --real-time-factor 1 -p sim:lockstep:=false --seed k``: the
node suite as separate processes over DDS, the sim integrating in real time without waiting for
the controller's answers, so that CPU delay, scheduling and DDS latency act on the loop as they
would on hardware (lockstep SIL hides them). The loop flown is the scenario's ``loop:`` (the
lab's defaults: onboard firmware Lee at 500 Hz, 100 Hz poses, 20 ms latency, 0.5 mm + 2 mrad
mocap noise, gyro rates). One plan per scenario is made first (``quadsafe plan``) and flown in
every run, so that the runs differ only by the noise seed and the machine's timing.

Printed per scenario: runs completed (target reached, trajectory completed, no failsafe, no
monitor violation), the failures with their reason, the worst max ||e_p|| / L_p and ||e_v|| / L_v
over the runs, and the machine's load average before and after (a loaded machine starves the
free-running controller: read the figures with it). ``--lockstep`` flies the same runs lockstep
for comparison.

The mixed rclpy/DDS graph: ``--rclpy controller,monitor --rclpy-setup /opt/ros/jazzy/setup.bash
--rclpy-setup WS/install/setup.bash`` (the workspace with quadsafe_msgs) flies the same runs with
those nodes under real rclpy and rmw_cyclonedds_cpp, the planner, the sim and the recorder on the
DDS backend (``quadsafe sil --rclpy``, cli/sil_rclpy.py); the lines are labelled ``mixed``. An
environment whose interpreter cannot import rclpy is refused before anything runs (exit 2).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks._machine import describe_run
from quadsafe_ros.cli.report import load_flight
from quadsafe_ros.cli.sil import ROLES
from quadsafe_ros.cli.sil_rclpy import parse_rclpy_nodes, probe_rclpy
from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.validation.flight_verdict import summarize

# Clear of the test suite's domains (30..99), bench_dds (29), bench_graph (28) and a user's default graph (0).
DEFAULT_DOMAIN = 27


def _quadsafe(*args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "quadsafe_ros", *args], capture_output=True, text=True, timeout=timeout, check=False
    )


def _load() -> str:
    return "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def rclpy_args(nodes: str | None, setup: list[str], python: str | None) -> list[str]:
    """The ``quadsafe sil`` options that run ``nodes`` under rclpy (none for the all-DDS graph)."""
    if not nodes:
        return []
    args = ["--rclpy", nodes]
    for script in setup:
        args += ["--rclpy-setup", script]
    return args + (["--rclpy-python", python] if python else [])


def fly(
    scenario: str, plan: Path, seed: int, domain: int, lockstep: bool, work: Path, mixed: list[str] | None = None
) -> tuple[bool, str, float, float, float]:
    """One SIL run: (ok, what went wrong, max ||e_p||/L_p, max ||e_v||/L_v, sim seconds per wall second
    over the recorded flight); ``mixed``: rclpy_args()."""
    bag = work / f"{scenario}-{seed}"
    args = ["sil", scenario, "--plan", str(plan), "--bag", str(bag), "--seed", str(seed), "--domain", str(domain)]
    if not lockstep:
        args += ["--real-time-factor", "1", "-p", "sim:lockstep:=false"]
    args += mixed or []
    proc = _quadsafe(*args, "--log-dir", str(work / f"logs-{scenario}-{seed}"), timeout=900)
    if not bag.is_dir():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["(no output)"]
        return False, f"no bag (exit {proc.returncode}): {tail[0]}", float("nan"), float("nan"), float("nan")
    flight = load_flight(bag)
    s = summarize(flight.log, flight.mission)
    pace = float("nan") if s.speedup is None else float(s.speedup)
    return s.ok, "; ".join(s.problems), s.ratio_p, s.ratio_v, pace


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_sil_runs", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 runs of the lab mission")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--scenario", nargs="+", default=["lab", "seed_5m"])
    ap.add_argument("--lockstep", action="store_true", help="fly lockstep instead (the comparison)")
    ap.add_argument("--domain", type=int, default=DEFAULT_DOMAIN)
    ap.add_argument("--keep", type=Path, help="keep the bags and logs in this directory")
    ap.add_argument("--rclpy", metavar="NODE[,NODE...]", help="run these nodes under rclpy: the mixed graph")
    ap.add_argument("--rclpy-setup", action="append", default=[], metavar="SCRIPT", help="sourced for them")
    ap.add_argument("--rclpy-python", metavar="PYTHON", help="their interpreter (quadsafe sil --rclpy-python)")
    a = ap.parse_args(argv)
    if (a.rclpy_setup or a.rclpy_python) and not a.rclpy:
        ap.error("--rclpy-setup / --rclpy-python need --rclpy NODE[,NODE...]")
    runs, scenarios = (2, ["lab"]) if a.quick else (a.runs, a.scenario)
    mixed = rclpy_args(a.rclpy, a.rclpy_setup, a.rclpy_python)
    graph = "all-DDS"
    if mixed:
        try:
            nodes = parse_rclpy_nodes(a.rclpy, (*ROLES, "planner"))
            rcl = probe_rclpy(a.rclpy_setup, a.rclpy_python)
        except QuadsafeError as exc:
            print(f"bench_sil_runs: {exc}", file=sys.stderr)
            return 2
        graph = "mixed"
        print(f"mixed graph: {rcl.describe(nodes)}; the others on the DDS backend")
    print(describe_run(dict(os.environ, ROS_DOMAIN_ID=str(a.domain)), "loopback (quadsafe sil: LOCALHOST)"))
    mode = "lockstep" if a.lockstep else "free-running, real time (-p sim:lockstep:=false --real-time-factor 1)"
    print(f"SIL {mode}, {graph} graph, {runs} runs per scenario, noise seeds 0..{runs - 1}")
    with tempfile.TemporaryDirectory(prefix="bench_sil_") as tmp:
        work = a.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for scenario in scenarios:
            plan = work / f"PLAN-{scenario}.json"
            made = _quadsafe("plan", scenario, "--out", str(plan), timeout=600)
            if made.returncode != 0:
                print(f"{scenario}: planning failed: {made.stderr.strip()}")
                return 1
            load0, t0 = _load(), time.monotonic()
            results = [fly(scenario, plan, k, a.domain, a.lockstep, work, mixed) for k in range(runs)]
            ok = sum(r[0] for r in results)
            worst_p = max(r[2] for r in results)
            worst_v = max(r[3] for r in results)
            pace = min(r[4] for r in results)
            print(
                f"{graph:7s} {scenario:8s} {ok}/{runs} runs completed with no failsafe and no violation; "
                f"worst max||e_p||/L_p {worst_p:.3f}, max||e_v||/L_v {worst_v:.3f}; "
                f"slowest sim {pace:.2f}x real time; "
                f"{time.monotonic() - t0:.0f} s wall; load {load0} -> {_load()}"
            )
            for k, (good, why, rp, rv, pk) in enumerate(results):
                verdict = "ok" if good else f"FAILED: {why}"
                print(f"{'':16s} seed {k}: e_p/L_p {rp:.3f}, e_v/L_v {rv:.3f}, sim {pk:.2f}x real time; {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
