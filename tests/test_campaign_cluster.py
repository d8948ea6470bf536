"""A campaign through a Dask cluster started by hand gives the local cluster's JSON, byte for byte.

The test starts ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1 (free
ports, each its own process group, stopped at the end whatever happens, bounded waits:
``compute.LocalDaskProcesses``), runs ``ppc-campaign --scheduler`` against them and the same
campaign on the default local cluster, and compares the two ``campaign.json`` files. No ROS:
the workers are Dask processes running the package's pure core.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from ppc_sim_pkg.compute import Compute, LocalDaskProcesses
from presets import CONFIG

pytestmark = [pytest.mark.core, pytest.mark.slow]

CAMPAIGN = [str(Path(sys.executable).with_name("ppc-campaign")), "--params",
            str(CONFIG / "paper_t2_1khz.yaml"), "--runs", "8", "--seed", "2026",
            "--duration", "3"]
CLI_TIMEOUT_S = 600.0  # [s] wall, generous: 2 shared cores


def campaign(out: Path, *more: str) -> str:
    proc = subprocess.run([*CAMPAIGN, "--out", str(out), *more], capture_output=True, text=True,
                          timeout=CLI_TIMEOUT_S, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def test_eight_runs_give_the_same_json_locally_and_on_a_scheduler_with_two_workers(
        tmp_path: Path) -> None:
    with LocalDaskProcesses(workers=2) as cluster:
        started = list(cluster.processes)  # the scheduler and the two workers
        with Compute(cluster.address) as client:
            assert client.worker_threads() == 2
        printed = campaign(tmp_path / "cluster", "--scheduler", cluster.address)
        assert f"8 runs on 2 worker thread(s) at {cluster.address}" in printed
    assert len(started) == 3 and all(proc.poll() is not None for proc in started)  # stopped
    campaign(tmp_path / "local")
    there = (tmp_path / "cluster" / "campaign.json").read_text()
    here = (tmp_path / "local" / "campaign.json").read_text()
    assert there == here
    doc = json.loads(here)
    runs = doc["presets"][0]["runs"]
    assert len(runs) == 8 and len({r["seed"] for r in runs}) == 8
    assert len({r["draws"]["payload_kg"] for r in runs}) == 8  # drawn, not one value
    reseeded = tmp_path / "reseeded"
    campaign(reseeded, "--seed", "2027", "--workers", "1")
    assert (reseeded / "campaign.json").read_text() != here
