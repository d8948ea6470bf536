"""Complete recordings: ten ``scripts/demo.py`` runs in a row beside a CPU hog.

A busy-loop process takes one of the machine's cores for the whole test (its other load is
whatever else runs). Each demo (lockstep, 1 s of simulated time, its own ROS_DOMAIN_ID)
must exit 0 with a closed bag that holds every topic from the first state: ``/joint_states``
and ``/clock`` at every period from t = 0 with each stamp once, a funnel sample and a
torque command for each state, the goal once, and ``ppc-analyze``'s report saying nothing
of a bag that starts mid-run. All ten are run, and every failure is reported.

Each demo gets a domain on which nobody else was seen (:mod:`domain_watch`); a demo whose
domain another test run joined meanwhile is not one of the ten (it is reported, and run
again, at most :data:`MAX_SHARED` times in all).
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bag_checks import assert_closed, assert_from_first_state, per_state_record
from domain_watch import quiet_domain
from ros_processes import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow]

RUNS = 10
MAX_SHARED = 10  # demos whose domain another test run joined, run again
DEMO_NODES = ("ppc_recorder", "ppc_controller", "ppc_sim", "ppc_demo")
DEMO_TIMEOUT_S = 300.0  # [s] wall per demo, generous: 2 shared cores and a hog


def _run_demo(out: Path, domain_id: int) -> subprocess.CompletedProcess[str]:
    args = [sys.executable, str(REPO / "scripts" / "demo.py"), "--case", "t1", "--duration", "1",
            "--out", str(out), "--domain-id", str(domain_id)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        stdout, stderr = proc.communicate(timeout=DEMO_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)  # the demo then stops what it started
        try:
            stdout, stderr = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            stdout, stderr = proc.communicate(timeout=30)
        stderr += f"\n(demo did not finish within {DEMO_TIMEOUT_S} s)"
    out.mkdir(parents=True, exist_ok=True)
    (out / "demo.out").write_text(stdout + "\n--- stderr ---\n" + stderr)
    return subprocess.CompletedProcess(args, proc.returncode, stdout, stderr)


def _check(out: Path, res: subprocess.CompletedProcess[str]) -> str:
    """One line about the run; raises AssertionError naming what is incomplete."""
    assert res.returncode == 0, f"exit {res.returncode}\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}"
    assert "STARTS MID-RUN" not in res.stdout, res.stdout
    assert re.search(r"funnel samples, t = 0\.000 \.\.", res.stdout), res.stdout
    bag = out / "bag"
    assert_closed(bag)
    record = per_state_record(bag)
    assert_from_first_state(record, lockstep=True, tail_tolerance=0)
    assert record.goal_count == 1, record.summary()
    return record.summary()


def test_ten_demos_beside_a_cpu_hog_record_every_topic_from_the_first_state(tmp_path: Path) -> None:
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
    results: list[str] = []
    failures: list[str] = []
    shared: list[str] = []
    try:
        i = 0
        while i < RUNS:
            out = tmp_path / f"demo{i}-{len(shared)}"
            watch = quiet_domain(DEMO_NODES)
            t0 = time.monotonic()
            try:
                res = _run_demo(out, watch.domain_id)
            finally:
                watch.look()
                watch.close()
            wall = time.monotonic() - t0
            if watch.foreign:
                shared.append(f"domain {watch.domain_id} joined by {sorted(watch.foreign)}")
                assert len(shared) <= MAX_SHARED, f"too many shared domains: {shared}"
                continue
            try:
                results.append(f"run {i}: {_check(out, res)} ({wall:.1f} s wall)")
            except AssertionError as exc:
                failures.append(f"run {i} ({wall:.1f} s wall): {exc}")
                results.append(f"run {i}: FAILED")
            i += 1
    finally:
        hog.kill()
        hog.wait(timeout=10)
    print("\n".join(results + [f"not counted, run again: {s}" for s in shared]))
    assert not failures, f"{len(failures)} of {RUNS} demos incomplete:\n" + "\n".join(failures)
