"""``scripts/demo.py`` end to end, shortened to 3 s of simulated time.

Sim, controller and recorder run as processes over DDS (on a domain nobody else was seen
on, :mod:`domain_watch`), then the recorded bag is analysed. The demo exits 0, prints the
table with the funnel held on every axis, the recorded run starts at t = 0 (the goal was
accepted before the sim stepped) and holds every per-state topic from the first state, and
it writes the three PNG figures. The bag recorded from the live nodes is decoded by an
independent reader (mcap + mcap_ros2).
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from bag_checks import assert_closed, assert_from_first_state, per_state_record
from domain_watch import quiet_domain

pytestmark = [pytest.mark.integration, pytest.mark.slow]

REPO = Path(__file__).resolve().parent.parent
DEMO_TIMEOUT_S = 400.0  # [s] wall, generous: 2 shared cores


def run_demo(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the demo; on a timeout SIGINT it (it then stops its own processes), SIGKILL last."""
    proc = subprocess.Popen([sys.executable, str(REPO / "scripts" / "demo.py"), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        out, err = proc.communicate(timeout=DEMO_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=90)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate(timeout=30)
        pytest.fail(f"demo did not finish within {DEMO_TIMEOUT_S} s:\n{out}\n{err}")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def demo_on_a_quiet_domain(case: str, duration: float, out: Path) -> str:
    """The demo of ``case`` for ``duration`` s into ``out`` on a domain nobody else joined; its output.

    Fails when the demo exits non-zero or another test run shared the domain.
    """
    watch = quiet_domain(("ppc_recorder", "ppc_controller", "ppc_sim", "ppc_demo"))
    try:
        res = run_demo("--case", case, "--duration", f"{duration:g}", "--out", str(out),
                       "--domain-id", str(watch.domain_id))
    finally:
        watch.look()
        watch.close()
    assert not watch.foreign, f"domain {watch.domain_id} shared with {sorted(watch.foreign)}"
    assert res.returncode == 0, res.stdout + res.stderr
    return res.stdout


def test_demo_t1_three_seconds(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    text = demo_on_a_quiet_domain("t1", 3.0, out)
    assert "sim mode lockstep" in text or "sim mode realtime" in text
    assert "FUNNEL HELD on every axis" in text
    for axis in ("x", "y", "z"):
        row = next((ln for ln in text.splitlines() if ln.split()[:1] == [axis]), None)
        assert row is not None and row.split()[2] == "held", row
    m = re.search(r"(\d+) funnel samples, t = ([\d.]+) \.\. ([\d.]+) s", text)
    assert m is not None, text
    assert float(m.group(2)) == 0.0  # the paper's scenario from t = 0
    assert float(m.group(3)) >= 2.9  # about DURATION s of simulated time
    assert int(m.group(1)) >= 2900  # 1 kHz
    assert "[complete]" in text
    for name in ("errors.png", "path.png", "torques.png"):
        png = out / "figures" / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert str(png) in text  # where they are is printed
    assert (out / "bag" / "metadata.yaml").is_file()
    # The bag of the live nodes, read by an independent reader (mcap + mcap_ros2, not
    # rosbags): every topic decodes, and the counts match what the recorder reported.
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts: dict[str, int] = {}
    (mcap_file,) = sorted((out / "bag").glob("*.mcap"))
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, msg in reader.iter_decoded_messages(log_time_order=False):
            assert msg is not None
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert set(counts) == {"/joint_states", "/torque_command", "/goal_pose", "/ppc/funnel", "/clock",
                           "/ppc/goal_status"}
    closed = re.search(r"closed .*: (\d+) messages \((.*)\)", text)
    assert closed is not None, text
    reported = {k: int(v) for k, v in (item.split("=") for item in closed.group(2).split(", "))}
    assert counts == reported
    assert counts["/joint_states"] >= 2900 and counts["/goal_pose"] == 1
    assert counts["/ppc/goal_status"] == 1  # the demo's goal, admitted by the first state
    assert_closed(out / "bag")
    assert_from_first_state(per_state_record(out / "bag"), lockstep=True)


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_demo_of_a_real_arm_regulates_its_full_pose(tmp_path: Path, robot: str) -> None:
    """``make demo ROBOT=panda`` (and ``ur5``), shortened: six components held, angles in deg.

    The pose preset on its URDF (example-robot-data), both nodes and the recorder live
    (lockstep), the goal with its orientation in the preset's base frame; the bag's table
    has the three position and the three orientation components, every one held.
    """
    out = tmp_path / "demo"
    text = demo_on_a_quiet_domain(robot, 2.0, out)
    assert "orientation [" in text  # the goal's quaternion was published with its position
    assert "FUNNEL HELD on every axis" in text
    for axis, unit in (("x", "m"), ("y", "m"), ("z", "m"), ("rx", "deg"), ("ry", "deg"), ("rz", "deg")):
        row = next((ln for ln in text.splitlines() if ln.split()[:1] == [axis]), None)
        assert row is not None, f"no row {axis} in:\n{text}"
        assert row.split()[1] == unit and row.split()[3] == "held", row
    assert "[complete]" in text
    assert (out / "figures" / "errors.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert_closed(out / "bag")
