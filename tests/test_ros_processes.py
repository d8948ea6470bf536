"""The process fixture itself: domain claims across processes, the command line, the clients.

A domain id this process claimed is locked for every other process, and the allocator
skips ids other processes hold; a :class:`NodeProcess` gets the program's own arguments
before ``--ros-args`` and the test's domain in its environment; ``RosEnv.run_python`` runs a
client to its end and fails, killing it, when it does not end in time.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import ros_processes
from ros_processes import DOMAIN_LOCKS, DOMAIN_RANGE, NodeProcess, RosEnv, next_domain_id

pytestmark = pytest.mark.integration
ros_env = ros_processes.ros_env

HOLD = """
import fcntl, os, sys
held = []
for domain in {ids!r}:  # those it can: this process and others may hold some already
    fd = os.open("{locks}/%d.lock" % domain, os.O_CREAT | os.O_RDONLY, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
    else:
        held.append(fd)
print("holding", flush=True)
sys.stdin.read()
"""


def free_domain() -> int:
    """An id of the range that no process holds right now (found by locking and unlocking)."""
    DOMAIN_LOCKS.mkdir(exist_ok=True)
    for domain in reversed(DOMAIN_RANGE):
        fd = os.open(DOMAIN_LOCKS / f"{domain}.lock", os.O_CREAT | os.O_RDONLY, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue
        finally:
            os.close(fd)
        return domain
    pytest.skip("every domain id of the range is held by other processes")


def hold(ids: list[int]) -> subprocess.Popen[str]:
    """A child process that locks those of ``ids`` it can, until its stdin closes."""
    child = subprocess.Popen([sys.executable, "-c", HOLD.format(ids=ids, locks=DOMAIN_LOCKS)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None and child.stdout.readline().strip() == "holding"
    return child


def release(child: subprocess.Popen[str]) -> None:
    """End a :func:`hold` child, releasing its locks."""
    child.communicate(timeout=10)


def test_the_allocator_skips_ids_other_processes_hold() -> None:
    spare = free_domain()
    child = hold([d for d in DOMAIN_RANGE if d != spare])
    try:
        assert next_domain_id() == spare
    finally:
        release(child)


def test_a_claimed_id_is_locked_for_other_processes() -> None:
    domain = next_domain_id()
    probe = textwrap.dedent(f"""
        import fcntl, os
        fd = os.open("{DOMAIN_LOCKS}/{domain}.lock", os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            print("held")
        else:
            print("free")
    """)
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=30)
    assert done.stdout.strip() == "held", done.stderr


def test_with_every_id_held_elsewhere_one_is_shared() -> None:
    spare = free_domain()
    child = hold([d for d in DOMAIN_RANGE if d != spare])
    try:
        other = hold([spare])
        try:
            assert next_domain_id() in DOMAIN_RANGE
        finally:
            release(other)
    finally:
        release(child)


def test_a_process_gets_its_arguments_and_the_domain(tmp_path: Path) -> None:
    script = 'echo "$@"; echo "domain=$ROS_DOMAIN_ID range=$ROS_AUTOMATIC_DISCOVERY_RANGE"'
    proc = NodeProcess("/bin/sh", domain_id=42, log_path=tmp_path / "sh.log",
                       args=["-c", script, "sh", "-o", "out"],
                       params_file="p.yaml", params={"flag": True, "gains": [1.0, 2.5]},
                       extra_args=["--log-level", "debug"])
    assert proc.wait(timeout=30) == 0
    proc.stop()
    lines = proc.output().splitlines()
    assert lines[0] == ("-o out --ros-args --params-file p.yaml -p flag:=true -p gains:=[1.0,2.5] "
                        "--log-level debug")
    assert lines[1] == "domain=42 range=LOCALHOST"


def test_without_ros_arguments_there_is_no_ros_args(tmp_path: Path) -> None:
    proc = NodeProcess("/bin/echo", domain_id=42, log_path=tmp_path / "echo.log", args=["plain"])
    assert proc.wait(timeout=30) == 0
    proc.stop()
    assert proc.output() == "plain\n"


def test_run_python_runs_a_client_on_the_domain(ros_env: RosEnv) -> None:
    done = ros_env.run_python("import os; print(os.environ['ROS_DOMAIN_ID'])", timeout=30)
    assert done.returncode == 0 and done.stdout.strip() == str(ros_env.domain_id)
    with pytest.raises(AssertionError, match="did not end within 0.5 s"):
        ros_env.run_python("import time; time.sleep(30)", timeout=0.5)
