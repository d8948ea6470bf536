#!/usr/bin/env python3
"""Benchmark of the live loop (a script, not a test): the node processes beside a bare rclpy echo.

Each ``--tree`` (a checkout of this repository, default the one holding this script; repeat
it for before/after) runs its own sources: ``python -m ppc_controller_pkg.controller_node``
and ``python -m ppc_sim_pkg.sim_node`` with ``<tree>/ppc_controller_pkg:<tree>/ppc_sim_pkg``
first on PYTHONPATH and the tree's ``--params`` file; the module files they resolve to are
checked to lie in the tree and printed. Then, in the same run, the bare echo of
``scripts/bench_echo.py``: a drive and an echo, two rclpy processes with the nodes' QoS,
the floor of Python + rclpy + DDS on this machine. Each system goes through:

1. Realtime, quiet (``--duration`` s after ``--settle`` s): the first command's delay
   after the first state (source timestamps, from the start of the run); CPU of each
   process [% of one core] (/proc/<pid>/stat utime + stime); the state rate (ticks, one
   stamp period each, per second of the publisher's clock); round trip p50/p99/max (a
   command's DDS source timestamp minus that of the last state published before it); the
   longest answer wait (a state to the first command after it); state period p99/max
   (source timestamps); deadline misses (``ppc/sim_status``: layout by
   ``layout.dim[0].label``, fields by name); whether the funnel held (``violation_count``
   of ``ppc/funnel``, nodes only).
2. Realtime, right after, ``--clients`` clients join, one every ``--client-period`` s,
   each doing what ``ros2 topic echo --once /joint_states`` does: the longest state gap
   and answer wait in a window around each client's start (start to its first message +
   0.5 s) and exit (that message to exit + 0.5 s); the deadline misses of the phase and
   the sim's longest skip (``max_skip``: deadlines skipped at once). A stall is anything
   more than one period late (a gap or a wait over two periods).
   Then (nodes only) the controller is killed (SIGKILL): the watchdog's reaction is the
   time from the last command to the first state with zero effort, against
   ``command_timeout``.
   Beside phases 1 and 2, a process with no ROS at all runs one Python thread on the
   same deadlines (``bench_echo.py tick``): its latest wake-up and its wake-ups more than
   a period late in each window are the floor this machine gives any thread (it costs
   about 2 % of a core).
3. Lockstep (fresh processes, ``--lockstep-duration`` s simulated): the real-time factor
   from the source timestamps of the first and the last step's states; every stamp
   answered by exactly one command.

This process is the probe: it takes the messages raw with their source timestamps and
sequence numbers, so its own delays do not enter the numbers and the messages it lost are
counted. The 1-minute load average is printed before and after each phase (the targets are
for a quiet machine). One ROS_DOMAIN_ID per run (``--domain``), discovery on the host.

``--pin P A`` starts the state publisher (sim, drive) on CPU P and the answerer (controller,
echo) on CPU A with ``taskset -c``, as ``ros2 run --prefix 'taskset -c A' ...`` would: each
process keeps its CPU's caches instead of sharing them with the other.

``--rounds N`` measures every system N times, rotating which goes first (on this VM the
system measured first often comes out a few points worse), prints each round's table, then
the median and range of every number over the rounds.

    git worktree add /tmp/before <commit>
    .venv/bin/python scripts/bench_live.py --tree /tmp/before --tree . [--duration 20]
                                           [--domain 80] [--json out.json] [--pin 0 1]
                                           [--rounds 3]
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import re
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import bench_echo
import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.core.wire import interface as wire
from ppc_controller_pkg.ros_glue.qos import profile, publisher_profile
from ppc_controller_pkg.ros_glue.realtime_scheduling import process_thread_ids
from ppc_sim_pkg.core.scenario import load_scenario
from rclpy.context import Context
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

SCRIPTS = Path(__file__).resolve().parent
CLK_TCK = os.sysconf("SC_CLK_TCK")
PROBE_QOS = profile(wire.reliable(20000))  # 20 s at 1 kHz
LATCHED = publisher_profile(wire.GOAL_POSE, wire.DEMO_NODE)  # the goal as the demo sends it
V1 = ("t", "steps", "deadline_misses", "watchdog_active", "rejected_commands", "saturated")
# label -> field names: the old status layout, the echo's, this checkout's (the interface's);
# a tree whose sim_node.py still holds its layout as literals (before the interface module)
# and its diagnostics_layout.py replace them.
LAYOUTS = {
    "ppc_sim_status_v1": V1,
    bench_echo.STATUS_LABEL: bench_echo.STATUS_FIELDS,
    wire.SIM_STATUS.label: wire.SIM_STATUS_FIELDS,
}
WINDOW_TAIL_NS = 500_000_000  # a client's windows reach this far past its message / exit [ns]


def literal_constants(path: Path, *names: str) -> list[Any] | None:
    """Module-level literal constants of a source file (read, not imported); None if absent."""
    try:
        body = ast.parse(path.read_text()).body
    except (OSError, SyntaxError):
        return None
    found = {t.id: n.value for n in body if isinstance(n, ast.Assign | ast.AnnAssign) and n.value
             for t in (n.targets if isinstance(n, ast.Assign) else [n.target]) if isinstance(t, ast.Name)}
    try:
        return [ast.literal_eval(found[name]) for name in names]
    except (KeyError, ValueError):
        return None


def funnel_names(fields: tuple[tuple[str, int], ...], m: int = 3) -> tuple[str, ...]:
    """The flat field names of a funnel layout: a per-axis field ``e`` gives ``e0 .. e{m-1}``."""
    return tuple(n for name, axes in fields for n in ([f"{name}{i}" for i in range(m)] if axes else [name]))


def funnel_layout(fields: tuple[tuple[str, int], ...]) -> dict[int, tuple[str, ...]]:
    """The flat names of a funnel layout by array length, for tasks of 1 to MAX_TASK_DIM components."""
    return {len(names): names for names in (funnel_names(fields, m)
                                            for m in range(1, diagnostics_layout.MAX_TASK_DIM + 1))}


Layout = tuple[str, ...] | dict[int, tuple[str, ...]]  # field names, or names by array length


def tree_layouts(tree: Path) -> dict[str, Layout]:
    """Status and funnel layouts by label: the known ones, then the tree's own."""
    layouts: dict[str, Layout] = {**LAYOUTS,
                                  diagnostics_layout.LAYOUT_LABEL: funnel_layout(diagnostics_layout.FIELDS)}
    sim = literal_constants(tree / "ppc_sim_pkg/ppc_sim_pkg/sim_node.py",
                            "SIM_STATUS_LABEL", "SIM_STATUS_FIELDS")
    funnel = literal_constants(tree / "ppc_controller_pkg/ppc_controller_pkg/core/wire/diagnostics_layout.py",
                               "LAYOUT_LABEL", "FIELDS")
    layouts.update([(sim[0], tuple(sim[1]))] if sim else [])
    layouts.update([(funnel[0], funnel_layout(funnel[1]))] if funnel else [])
    return layouts


def decode(raw: bytes, layouts: dict[str, Layout]) -> dict[str, float] | None:
    """A serialized Float64MultiArray as {field: value} by its label (and length); None if unknown.

    A message of several samples (the controller's funnel batches): its last sample.
    """
    msg = deserialize_message(raw, Float64MultiArray)
    try:
        label, rows = diagnostics_layout.message_rows([(d.label, d.size) for d in msg.layout.dim],
                                                      msg.data)
    except ValueError:
        return None
    data = rows[-1].tolist()
    layout = layouts.get(label or "", ())
    fields = layout.get(len(data), ()) if isinstance(layout, dict) else layout
    return dict(zip(fields, data, strict=True)) if fields and len(fields) == len(data) else None


def positive_int(text: str) -> int:
    """An argparse type: an int >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def wait_until(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``predicate`` every 20 ms; TimeoutError naming ``what`` after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


class Probe:
    """A node in its own context whose thread takes the messages raw, without an executor.

    Per message it keeps the DDS source timestamp [ns], the header stamp [ns] (states) and
    the writer's sequence number in :attr:`rows`; the serialized states, status and funnel
    messages in :attr:`raw`.
    """

    TOPICS = {"states": (wire.JOINT_STATES.absolute, JointState),
              "commands": (wire.TORQUE_COMMAND.absolute, Float64MultiArray),
              "status": (wire.SIM_STATUS_TOPIC.absolute, Float64MultiArray),
              "funnel": (wire.FUNNEL.absolute, Float64MultiArray)}

    def __init__(self, domain: int):
        """Subscribe to :attr:`TOPICS` on ``domain`` and start taking messages."""
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("bench_probe", context=self.context)
        self.lock = threading.Lock()
        self.rows: dict[str, list[tuple[int, int, int]]] = {key: [] for key in self.TOPICS}
        self.raw: dict[str, list[bytes]] = {"status": [], "funnel": [], "states": []}
        self.subs = {key: self.node.create_subscription(t, topic, lambda _m: None, PROBE_QOS)
                     for key, (topic, t) in self.TOPICS.items()}
        self._running = True
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        while self._running:
            for key, sub in self.subs.items():
                while (got := sub.handle.take_message(sub.msg_type, True)) is not None:
                    raw, info = got
                    stamp = 0
                    if key == "states":  # CDR: 4 bytes of encapsulation, then stamp sec, nanosec
                        sec, nsec = struct.unpack_from("<iI" if raw[1] & 1 else ">iI", raw, 4)
                        stamp = sec * 1_000_000_000 + nsec
                    with self.lock:
                        self.rows[key].append((info["source_timestamp"], stamp,
                                               info["publication_sequence_number"]))
                        if key in self.raw:
                            self.raw[key].append(raw)
            time.sleep(0.005)

    def newest(self, key: str) -> tuple[int, int]:
        """(source timestamp, stamp) of the last message of ``key``; (-1, -1) before any."""
        rows = self.rows[key]
        return rows[-1][:2] if rows else (-1, -1)

    def array(self, key: str) -> np.ndarray:
        """The rows of ``key`` so far: (source timestamp, stamp, sequence number) [ns, -]."""
        with self.lock:
            return np.array(self.rows[key], dtype=np.int64).reshape(-1, 3)

    def at(self, key: str, t_ns: int, layouts: dict[str, Layout]) -> dict[str, float] | None:
        """The last status or funnel message published at or before ``t_ns``, by field."""
        with self.lock:
            i = int(np.searchsorted([r[0] for r in self.rows[key]], t_ns, side="right")) - 1
            return decode(self.raw[key][i], layouts) if i >= 0 else None

    def goal(self, position: tuple[float, ...], frame: str = "base_link",
             orientation: tuple[float, ...] = ()) -> None:
        """Publish the goal (transient local, as ros2 topic pub).

        ``position`` [m] and ``orientation`` (x, y, z, w; none: the identity) in ``frame``.
        """
        pub = self.node.create_publisher(PoseStamped, wire.GOAL_POSE.absolute, LATCHED)
        wait_until(lambda: pub.get_subscription_count() > 0, 30, "the goal subscription")
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in (orientation or (0.0, 0.0, 0.0, 1.0)))
        pub.publish(msg)

    def close(self) -> None:
        """Stop taking messages, destroy the node, shut the context down."""
        self._running = False
        self._thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Proc:
    """A process with its output in a log file; stop() sends SIGINT, then SIGKILL after 10 s."""

    def __init__(self, name: str, cmd: list[str], env: dict[str, str], cwd: Path, log: Path):
        """Start ``cmd`` in ``cwd`` with ``env``, its output to ``log``; ``name`` is for messages."""
        self.name, self.log = name, log
        with open(log, "wb") as out:
            self.proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=cwd)

    def check(self) -> None:
        """Raise RuntimeError (naming the log) if the process has exited."""
        if self.proc.poll() is not None:
            raise RuntimeError(f"{self.name} exited ({self.proc.returncode}), see {self.log}")

    def wait_for_output(self, pattern: str, timeout: float) -> None:
        """Wait until the log matches the regex ``pattern``; fail if the process exits."""
        wait_until(lambda: self.check() or bool(re.search(pattern, self.log.read_text(errors="replace"))),
                   timeout, f"{pattern!r} from {self.name} ({self.log})")

    def cpu_s(self) -> float:
        """The CPU time the process has used so far, user plus system [s]."""
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime

    def scheduling(self) -> str:
        """The policies of the process's threads, e.g. ``FIFO 20+OTHER 0``."""
        names, got = {os.SCHED_FIFO: "FIFO", os.SCHED_RR: "RR", os.SCHED_OTHER: "OTHER"}, set()
        for tid in process_thread_ids(self.proc.pid):
            try:
                policy = names.get(os.sched_getscheduler(tid), "?")
                got.add(f"{policy} {os.sched_getparam(tid).sched_priority}")
            except OSError:
                pass
        return "+".join(sorted(got))

    def stop(self) -> None:
        """SIGINT, then SIGKILL if it has not exited after 10 s."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


class System:
    """How to start one system (``tree`` None: the bare echo): its state publisher and answerer."""

    def __init__(self, tree: Path | None, params: str, env: dict[str, str], logs: Path,
                 pin: tuple[int, int] | None = None):
        """Describe the system of ``tree`` (None: the bare echo).

        Args:
            tree: A checkout whose nodes to run (its sources first on PYTHONPATH).
            params: The preset, relative to the tree unless absolute.
            env: The processes' environment (domain, discovery range).
            logs: Where the processes' logs go.
            pin: (CPU of the state publisher, CPU of the answerer): each process is started
                under ``taskset -c`` on its CPU (what ``ros2 run --prefix 'taskset -c N'``
                does); None: the scheduler places them.

        Raises:
            RuntimeError: ``python -m`` would not run the tree's own node modules.
        """
        self.tree, self.env, self.logs, self.pin = tree, dict(env), logs, pin
        self.yaml = Path(params) if Path(params).is_absolute() else (tree or SCRIPTS.parent) / params
        self.scenario = load_scenario(str(self.yaml))
        self.period_ns = self.scenario.sim.period_ns
        if tree is None:
            self.label, self.layouts, self.cwd, self.roles = "bare echo", LAYOUTS, SCRIPTS, ("drive", "echo")
            self.origins = [str(SCRIPTS / "bench_echo.py")]
            return
        described = subprocess.run(["git", "-C", str(tree), "describe", "--always", "--dirty"],
                                   capture_output=True, text=True, timeout=30).stdout.strip()
        self.label, self.layouts, self.cwd = f"{tree.name} {described}", tree_layouts(tree), tree
        self.roles = ("sim", "controller")
        self.env["PYTHONPATH"] = ":".join([f"{tree}/ppc_controller_pkg", f"{tree}/ppc_sim_pkg"]
                                          + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        code = ("import importlib.util as u\nfor m in ('ppc_controller_pkg.controller_node', "
                "'ppc_sim_pkg.sim_node'): print(u.find_spec(m).origin)")
        self.origins = subprocess.run([sys.executable, "-c", code], env=self.env, cwd=tree,
                                      capture_output=True, text=True, timeout=60).stdout.split()
        if len(self.origins) != 2 or not all(Path(o).resolve().is_relative_to(tree) for o in self.origins):
            raise RuntimeError(f"{tree}: python -m would run {self.origins}, not the tree's nodes")

    def start(self, mode: str, probe: Probe) -> list[Proc]:
        """The answerer (nodes: once it accepted the goal), then the state publisher."""
        procs: list[Proc] = []

        def run(name: str, args: list[str]) -> Proc:
            log = self.logs / f"{self.label.replace(' ', '_')}_{mode}_{name}.log"
            publisher = name in ("sim", "drive")
            prefix = ([] if self.pin is None
                      else ["taskset", "-c", str(self.pin[0] if publisher else self.pin[1])])
            procs.append(Proc(name, [*prefix, sys.executable, *args], self.env, self.cwd, log))
            return procs[-1]
        try:
            if self.tree is None:
                run("echo", [str(SCRIPTS / "bench_echo.py"), "echo"]).wait_for_output("spinning", 30)
                run("drive", [str(SCRIPTS / "bench_echo.py"), "drive", "--mode", mode,
                              "--rate", f"{1e9 / self.period_ns:g}", "--wait-for-subscribers", "2"])
            else:
                ros = ["--ros-args", "--params-file", str(self.yaml)]
                ctrl = run("controller", ["-m", "ppc_controller_pkg.controller_node", *ros])
                probe.goal(self.scenario.goal_position, self.scenario.controller_node.base_frame,
                           self.scenario.goal_orientation)
                ctrl.wait_for_output("accepted", 60)
                run("sim", ["-m", "ppc_sim_pkg.sim_node", *ros, "-p", f"mode:={mode}",
                            "-p", "wait_for_subscribers:=2"])  # the controller and the probe
        except BaseException:
            stop_all(procs)
            raise
        return procs


def stop_all(procs: list[Proc]) -> None:
    """Stop ``procs``, the last started first."""
    for proc in reversed(procs):
        proc.stop()


def load1() -> float:
    """The 1-minute load average, rounded to 0.01."""
    return round(os.getloadavg()[0], 2)


def sleep_alive(seconds: float, procs: list[Proc]) -> None:
    """Sleep, failing as soon as one of ``procs`` has exited."""
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        for p in procs:
            p.check()
        time.sleep(min(left, 0.1))


def first_per_stamp(states: np.ndarray) -> np.ndarray:
    """The states without republications (the first publication of each stamp)."""
    _, index = np.unique(states[:, 1], return_index=True)
    return states[np.sort(index)]


def lost(rows: np.ndarray, t0: int, t1: int) -> int:
    """Messages published in [t0, t1) that the probe did not get (sequence number gaps)."""
    w = rows[(rows[:, 0] >= t0) & (rows[:, 0] < t1)]
    return int(w[-1, 2] - w[0, 2] + 1 - np.unique(w[:, 2]).size) if len(w) else 0


def loop_metrics(probe: Probe, t0: int, t1: int) -> dict[str, float]:
    """Round trip, answer wait and state period [ms] of what was published in [t0, t1) [ns]."""
    raw, cmds = probe.array("states"), probe.array("commands")
    states = first_per_stamp(raw)
    src, seq, csrc = states[:, 0], states[:, 2], cmds[:, 0]
    lo, hi = max(int(np.searchsorted(src, t0)) - 1, 0), int(np.searchsorted(src, t1))
    period = np.diff(src[lo:hi])[np.diff(seq[lo:hi]) == 1] * 1e-6  # not across a lost state
    cwin = csrc[(csrc >= t0) & (csrc < t1)]
    before = np.searchsorted(src, cwin, side="right") - 1
    rtt = (cwin - src[before])[before >= 0] * 1e-6
    win = src[int(np.searchsorted(src, t0)):hi]
    after = np.searchsorted(csrc, win, side="right")  # the first command after each state
    end = max(src[-1], csrc[-1]) if csrc.size else src[-1]  # unanswered: waited at least until here
    wait = (np.where(after < csrc.size, csrc[np.minimum(after, csrc.size - 1)], end) - win) * 1e-6

    def q(a: np.ndarray, p: float) -> float:
        return float(np.percentile(a, p)) if a.size else float("nan")

    return {"rtt_p50": q(rtt, 50), "rtt_p99": q(rtt, 99), "rtt_max": q(rtt, 100),
            "wait_max": q(wait, 100), "period_p99": q(period, 99), "period_max": q(period, 100),
            "states": int(win.size), "commands": int(cwin.size),
            "lost": lost(raw, t0, t1) + lost(cmds, t0, t1)}


def tick_rate(states: np.ndarray, t0: int, t1: int, period_ns: int) -> float:
    """Ticks per second [Hz] of the states published in [t0, t1) [ns, source time].

    ``states`` holds rows (source timestamp, stamp, sequence number), republications
    dropped; a tick advances the stamp by ``period_ns``, so lost states do not lower it.
    """
    w = states[(states[:, 0] >= t0) & (states[:, 0] < t1)]
    if len(w) < 2:
        return float("nan")
    return float((w[-1, 1] - w[0, 1]) / period_ns / ((w[-1, 0] - w[0, 0]) * 1e-9))


def first_command_delay_ms(states: np.ndarray, commands: np.ndarray) -> float:
    """From the first state's publication to the first command's [ms, source time]."""
    if not len(states) or not len(commands):
        return float("nan")
    return float((commands[0, 0] - states[0, 0]) * 1e-6)


def watchdog_reaction_ms(states: np.ndarray, zero_effort: np.ndarray,
                         commands: np.ndarray) -> float:
    """From the last command to the first later state with zero effort [ms, source time].

    ``zero_effort[i]`` says whether state row ``i`` carries an all-zero effort; NaN when no
    such state follows the last command.
    """
    if not len(commands):
        return float("nan")
    last = commands[-1, 0]
    later = np.flatnonzero((states[:, 0] > last) & zero_effort)
    return float((states[later[0], 0] - last) * 1e-6) if later.size else float("nan")


def settle_probe(probe: Probe, t_ns: int) -> None:
    """Wait (at most 30 s) until the probe holds what was published up to ``t_ns``."""
    try:
        wait_until(lambda: min(probe.newest(k)[0] for k in ("states", "commands", "status")) >= t_ns,
                   30, "the probe to catch up")
    except TimeoutError as exc:
        print(f"  warning: {exc}", flush=True)


def counted(system: System, probe: Probe, t0: int, t1: int) -> dict[str, float | None]:
    """Deadline misses and steps between the statuses published at t0 and t1 [ns]."""
    st0, st1 = probe.at("status", t0, system.layouts), probe.at("status", t1, system.layouts)
    if st0 is None or st1 is None:
        return {"misses": None, "steps": None, "max_consecutive_misses": None, "max_skip": None}
    return {"misses": st1["deadline_misses"] - st0["deadline_misses"], "steps": st1["steps"] - st0["steps"],
            "max_consecutive_misses": st1.get("max_consecutive_misses"), "max_skip": st1.get("max_skip")}


def quiet_phase(probe: Probe, system: System, procs: list[Proc], seconds: float) -> dict[str, Any]:
    """Phase 1: ``seconds`` of the running system left alone; its loop metrics, CPU, rate."""
    load0, w0, cpu0, m0 = load1(), time.time_ns(), [p.cpu_s() for p in procs], time.monotonic()
    sleep_alive(seconds, procs)
    cpu1, m1, w1 = [p.cpu_s() for p in procs], time.monotonic(), time.time_ns()
    settle_probe(probe, w1)
    funnel = probe.at("funnel", w1, system.layouts)
    rate = tick_rate(first_per_stamp(probe.array("states")), w0, w1, system.period_ns)
    return {**loop_metrics(probe, w0, w1), **counted(system, probe, w0, w1), "load": [load0, load1()],
            "rate_hz": rate, "window": (w0, w1),
            "funnel_violations": None if funnel is None else funnel.get("violation_count"),
            "cpu": {p.name: (c1 - c0) / (m1 - m0) * 100 for p, c0, c1 in zip(procs, cpu0, cpu1, strict=True)},
            "scheduling": {p.name: p.scheduling() for p in procs}}


def run_client(index: int, env: dict[str, str]) -> dict[str, Any]:
    """One ``bench_echo.py client``: its start, first message (None: none) and exit [ns]."""
    start = time.time_ns()
    cmd = [sys.executable, str(SCRIPTS / "bench_echo.py"), "client", "--index", str(index)]
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env, text=True)
    try:
        out, _ = child.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        child.kill()
        out, _ = child.communicate(timeout=10)
    times = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    return {"start": start, "got": times.get("got"), "exit": time.time_ns()}


def clients_phase(probe: Probe, system: System, procs: list[Proc], count: int,
                  period: float) -> dict[str, Any]:
    """Phase 2: ``count`` clients joining, one every ``period`` [s]; the stalls around each."""
    load0, w0, clients = load1(), time.time_ns(), []
    for i in range(count):
        spawn = time.monotonic()
        clients.append(run_client(i, system.env))
        sleep_alive(max(0.0, spawn + period - time.monotonic()), procs)
    sleep_alive(WINDOW_TAIL_NS * 1e-9, procs)
    w1 = time.time_ns()
    settle_probe(probe, w1)
    for c in clients:
        middle = c["got"] or c["exit"]
        c["join"] = loop_metrics(probe, c["start"], middle + WINDOW_TAIL_NS)
        c["leave"] = loop_metrics(probe, middle, c["exit"] + WINDOW_TAIL_NS)
        c["first_message_s"] = None if c["got"] is None else (c["got"] - c["start"]) * 1e-9

    def worst(key: str) -> float:
        return max(c[w][key] for c in clients for w in ("join", "leave"))

    return {**counted(system, probe, w0, w1), "load": [load0, load1()], "clients": clients,
            "window": (w0, w1),
            "gap_max": worst("period_max"), "wait_max": worst("wait_max"),
            "answered": sum(c["got"] is not None for c in clients),
            "slowest_first_message_s": max(c["first_message_s"] or float("inf") for c in clients),
            "lost": loop_metrics(probe, w0, w1)["lost"]}


def watchdog_phase(probe: Probe, system: System, procs: list[Proc]) -> dict[str, Any]:
    """Kill the controller; how long until the sim publishes zero effort (nodes only)."""
    if system.tree is None:
        return {"reaction_ms": None, "timeout_ms": None}
    timeout_s = system.scenario.sim.command_timeout
    controller = next(p for p in procs if p.name == "controller")
    killed = time.time_ns()
    controller.proc.kill()
    controller.proc.wait(timeout=10)
    sleep_alive(timeout_s + 0.5, [p for p in procs if p is not controller])
    target = killed + round((timeout_s + 0.4) * 1e9)  # commands have stopped: states only
    wait_until(lambda: probe.newest("states")[0] >= target, 30, "the states after the kill")
    with probe.lock:
        rows = np.array(probe.rows["states"], dtype=np.int64).reshape(-1, 3)
        raw = list(probe.raw["states"])
    after = rows[:, 0] > killed - 1_000_000_000  # decode only the last second before on
    zero = np.zeros(len(rows), dtype=bool)
    zero[after] = [not any(deserialize_message(r, JointState).effort)
                   for r, a in zip(raw, after, strict=True) if a]
    return {"reaction_ms": watchdog_reaction_ms(rows, zero, probe.array("commands")),
            "timeout_ms": timeout_s * 1e3}


def tick_floor(rows: np.ndarray, window: tuple[int, int], period_ns: int) -> dict[str, float]:
    """The bare tick thread's latest wake-up [ms] and wake-ups later than a period, in ``window``."""
    late = rows[(rows[:, 0] >= window[0]) & (rows[:, 0] < window[1]), 1]
    return {"max_ms": float(late.max()) * 1e-6 if late.size else float("nan"),
            "over_period": int(np.sum(late > period_ns)), "ticks": int(late.size)}


def realtime(system: System, domain: int, args: argparse.Namespace) -> dict[str, Any]:
    """The realtime run of ``system``: first command, quiet, clients, watchdog phases.

    Beside it, from start to the end of the clients, the bare tick thread of
    ``bench_echo.py tick``: what the machine gives a thread without ROS in the same windows.
    """
    probe, procs = Probe(domain), []
    floor_file = system.logs / f"{system.label.replace(' ', '_')}_tick.npy"
    floor = Proc("tick", [sys.executable, str(SCRIPTS / "bench_echo.py"), "tick", "--out", str(floor_file),
                          "--rate", f"{1e9 / system.period_ns:g}"],
                 {k: v for k, v in system.env.items() if k != "PYTHONPATH"}, SCRIPTS,  # this tree's
                 system.logs / f"{system.label.replace(' ', '_')}_tick.log")
    try:
        procs = system.start("realtime", probe)
        wait_until(lambda: min(len(probe.rows[k]) for k in ("states", "commands", "status")) > 0
                   and len(probe.rows["commands"]) > 100, 60, f"{system.label}: states, commands, a status")
        first = first_command_delay_ms(probe.array("states"), probe.array("commands"))
        sleep_alive(args.settle, procs)
        quiet = quiet_phase(probe, system, procs, args.duration)
        joins = clients_phase(probe, system, procs, args.clients, args.client_period)
        floor.stop()
        rows = np.load(floor_file)
        quiet["tick_floor"] = tick_floor(rows, quiet["window"], system.period_ns)
        joins["tick_floor"] = tick_floor(rows, joins["window"], system.period_ns)
        watchdog = watchdog_phase(probe, system, procs)
        return {"quiet": {**quiet, "first_command_ms": first}, "joins": joins, "watchdog": watchdog}
    finally:
        stop_all([*procs, floor])
        probe.close()


def lockstep(system: System, domain: int, args: argparse.Namespace) -> dict[str, Any]:
    """Phase 3: a lockstep run of ``system``; its real-time factor and completeness."""
    probe, procs, load0 = Probe(domain), [], load1()
    period, end = system.period_ns, round(args.lockstep_duration * 1e9)
    try:
        procs = system.start("lockstep", probe)
        wait_until(lambda: probe.newest("states")[1] >= end, args.lockstep_duration * 20 + 60,
                   f"{system.label}: lockstep to t={args.lockstep_duration} s")
        time.sleep(0.3)  # the last answers reach the probe
    finally:
        stop_all(procs)
        probe.close()
    raw, cmds = probe.array("states"), probe.array("commands")
    states = first_per_stamp(raw)
    states = states[states[:, 1] <= end]
    answers = np.diff(np.searchsorted(cmds[:, 0], states[:, 0]))  # commands between two states
    first = states[states[:, 1] == period, 0]
    wall = (states[-1, 0] - first[0]) * 1e-9 if first.size else float("nan")
    span = (states[0, 0], states[-1, 0] + 1)
    return {"load": [load0, load1()], "rtf": (end - period) * 1e-9 / wall, "wall_s": wall,
            "complete": bool(np.array_equal(states[:, 1], np.arange(0, end + 1, period))),
            "steps": end // period, "answered_once": int(np.sum(answers == 1)),
            "lost": lost(raw, *span) + lost(cmds, *span)}


def f(value: float | None, fmt: str = ".3f") -> str:
    """``value`` formatted with ``fmt``; "n/a" for None or NaN."""
    return "n/a" if value is None or value != value else format(value, fmt)


def rows(r: dict[str, Any], system: System) -> list[tuple[str, str, str, bool | None]]:
    """(metric, value, target, verdict or None) of one system."""
    q, j, ls = r["realtime"]["quiet"], r["realtime"]["joins"], r["lockstep"]
    wd = r["realtime"]["watchdog"]
    cpu_pub, cpu_ans = (q["cpu"][name] for name in system.roles)
    two, stall = 2 * system.period_ns * 1e-6, max(j["gap_max"], j["wait_max"])
    nominal = 1e9 / system.period_ns
    wd_bound = None if wd["timeout_ms"] is None else wd["timeout_ms"] + two

    def misses(d: dict[str, Any]) -> str:
        return f"{d['misses']:.0f}/{d['steps']:.0f} ({d['misses'] / d['steps']:.2%})" if d["steps"] else "n/a"

    def check(value: float | None, ok: Callable[[float], bool]) -> bool | None:
        return None if value is None or value != value else ok(value)

    return [
        ("processes", " + ".join(system.roles), "", None),
        ("scheduling (threads)", " | ".join(q["scheduling"][name] for name in system.roles), "", None),
        ("first state -> first command [ms]", f(q["first_command_ms"], ".1f"), "< 1000",
         check(q["first_command_ms"], lambda v: v < 1000)),
        ("CPU, state publisher [% core]", f(cpu_pub, ".1f"), "<= 30", cpu_pub <= 30),
        ("CPU, answerer [% core]", f(cpu_ans, ".1f"), "<= 30", cpu_ans <= 30),
        ("commands / states", f"{q['commands']}/{q['states']}", "", None),
        ("state rate [Hz]", f(q["rate_hz"], ".1f"), f"{nominal:g} +- 5 %",
         check(q["rate_hz"], lambda v: abs(v - nominal) <= 0.05 * nominal)),
        ("round trip p50 [ms]", f(q["rtt_p50"]), "", None),
        ("round trip p99 [ms]", f(q["rtt_p99"]), "", None),
        ("round trip max [ms]", f(q["rtt_max"]), "", None),
        ("answer wait max [ms]", f(q["wait_max"]), "", None),
        ("state period p99 [ms]", f(q["period_p99"]), "", None),
        ("state period max [ms]", f(q["period_max"]), "", None),
        ("deadline misses", misses(q), "< 0.5 %", check(q["steps"], lambda n: q["misses"] < 0.005 * n)),
        ("funnel violations", f(q["funnel_violations"], ".0f"), "0 (held)",
         check(q["funnel_violations"], lambda v: v == 0)),
        ("bare tick thread: latest wake-up [ms]", f(q["tick_floor"]["max_ms"]), "", None),
        ("bare tick thread: > 1 period late", f"{q['tick_floor']['over_period']}/{q['tick_floor']['ticks']}",
         "", None),
        ("load avg before/after quiet", "{} / {}".format(*q["load"]), "", None),
        ("joins: longest state gap [ms]", f(j["gap_max"]), "", None),
        ("joins: longest answer wait [ms]", f(j["wait_max"]), "", None),
        ("joins: longest stall [ms]", f(stall), f"<= {two:g}", check(stall, lambda v: v <= two)),
        ("joins: bare tick thread latest [ms]", f(j["tick_floor"]["max_ms"]), "", None),
        ("joins: bare tick > 1 period late", f"{j['tick_floor']['over_period']}/{j['tick_floor']['ticks']}",
         "", None),
        ("joins: deadline misses", misses(j), "", None),
        ("joins: longest skip [periods]", f(j["max_skip"], ".0f"), "", None),
        ("max consecutive misses (status)", f(j["max_consecutive_misses"], ".0f"), "<= 1",
         check(j["max_consecutive_misses"], lambda v: v <= 1)),
        ("joins: clients answered", f"{j['answered']}/{len(j['clients'])}", "", None),
        ("joins: slowest first message [s]", f(j["slowest_first_message_s"], ".2f"), "", None),
        ("load avg before/after joins", "{} / {}".format(*j["load"]), "", None),
        ("watchdog: command -> 0 torque [ms]", f(wd["reaction_ms"], ".1f"),
         "" if wd_bound is None else f"<= {wd_bound:g}",
         None if wd_bound is None else check(wd["reaction_ms"], lambda v: v <= wd_bound)),
        ("lockstep real-time factor", f(ls["rtf"], ".2f") + "x", ">= 2x", check(ls["rtf"], lambda v: v >= 2)),
        ("lockstep steps answered once", f"{ls['answered_once']}/{ls['steps']}", "all",
         ls["complete"] and ls["answered_once"] == ls["steps"]),
        ("load avg before/after lockstep", "{} / {}".format(*ls["load"]), "", None),
        ("probe lost (quiet/joins/lockstep)", f"{q['lost']}/{j['lost']}/{ls['lost']}", "0", None),
    ]


def print_table(results: list[tuple[System, dict[str, Any]]]) -> None:
    """One column per system, one row per metric, each marked ok or MISS against its target."""
    table = [rows(r, s) for s, r in results]
    cells = [[v + ("" if ok is None else " ok" if ok else " MISS") for _, v, _, ok in t] for t in table]
    widths = [max(len(s.label), *map(len, col)) for (s, _), col in zip(results, cells, strict=True)]

    def line(name: str, values: list[str], target: str) -> None:
        row = " ".join(f"{v:>{w}s}" for v, w in zip(values, widths, strict=True))
        print(f"{name:34s} {row}  {target}")

    line("metric", [s.label for s, _ in results], "target")
    for i, (name, _, target, _) in enumerate(table[0]):
        line(name, [col[i] for col in cells], target)


def headline_number(cell: str) -> float | None:
    """The number a table cell stands for: the percentage of ``a/b (x%)``, else its first number.

    None for a cell of words (a scheduling policy, ``n/a``).
    """
    if re.search(r"[A-Za-z]{2,}", cell):
        return None
    share = re.search(r"\(([-0-9.]+)%\)", cell)
    first = share or re.search(r"[-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?", cell)
    return float(first.group(1 if share else 0)) if first else None


def print_summary(rounds: list[list[tuple[System, dict[str, Any]]]]) -> None:
    """Per metric and system: the median over the rounds and [min, max]; n/a where none had one."""
    labels = [s.label for s, _ in rounds[0]]
    values: dict[str, dict[str, list[float]]] = {}
    names: list[str] = []
    for results in rounds:
        for s, r in results:
            for name, cell, _, _ in rows(r, s):
                if name not in values:
                    values[name] = {}
                    names.append(name)
                number = headline_number(cell)
                if number is not None:
                    values[name].setdefault(s.label, []).append(number)
    print(f"\nover {len(rounds)} rounds, who went first rotating: median [min, max]")
    cells = {name: [(f"{np.median(v):.4g} [{min(v):.4g}, {max(v):.4g}]"
                     if (v := values[name].get(label)) else "n/a") for label in labels]
             for name in names}
    widths = [max(len(label), *(len(cells[n][i]) for n in names)) for i, label in enumerate(labels)]
    print(f"{'metric':34s} " + " ".join(f"{label:>{w}s}" for label, w in zip(labels, widths, strict=True)))
    for name in names:
        print(f"{name:34s} " + " ".join(f"{c:>{w}s}" for c, w in zip(cells[name], widths, strict=True)))


def main() -> int:
    """Measure each ``--tree`` and the bare echo; 1 if a system could not be measured."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tree", action="append", type=Path,
                        help="a checkout to measure (repeat for before/after; default: this one)")
    parser.add_argument("--params", default="config/paper_t2_1khz.yaml", help="relative to each tree")
    parser.add_argument("--duration", type=float, default=20.0, help="quiet realtime window [s]")
    parser.add_argument("--settle", type=float, default=1.0, help="realtime, before measuring [s]")
    parser.add_argument("--clients", type=positive_int, default=5, help="clients that join (>= 1)")
    parser.add_argument("--client-period", type=float, default=2.0, help="[s] between client starts")
    parser.add_argument("--lockstep-duration", type=float, default=10.0, help="simulated [s]")
    parser.add_argument("--domain", type=int, default=60 + os.getpid() % 20, help="ROS_DOMAIN_ID")
    parser.add_argument("--json", type=Path, help="write every number here")
    parser.add_argument("--rounds", type=positive_int, default=1,
                        help="measure every system this many times, rotating who goes first, and "
                             "print the median and range of each number (the system measured "
                             "first often comes out worse here)")
    parser.add_argument("--pin", type=int, nargs=2, metavar=("PUBLISHER_CPU", "ANSWERER_CPU"),
                        help="start the sim (drive) and the controller (echo) under taskset -c")
    args = parser.parse_args()
    logs = Path(tempfile.mkdtemp(prefix="bench_live_"))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain), PYTHONUNBUFFERED="1",
               RCUTILS_LOGGING_BUFFERED_STREAM="0")
    pin = tuple(args.pin) if args.pin else None
    systems = [System(t.resolve(), args.params, env, logs, pin)  # type: ignore[arg-type]
               for t in (args.tree or [SCRIPTS.parent])]
    systems.append(System(None, args.params, env, logs, pin))  # type: ignore[arg-type]
    print(f"domain {args.domain}, logs in {logs}, load avg {os.getloadavg()}")
    if pin:
        print(f"  pinned: state publisher on CPU {pin[0]}, answerer on CPU {pin[1]} (taskset -c)")
    for s in systems:
        print(f"  {s.label}: {', '.join(s.origins)}, {s.yaml}")
    rounds: list[list[tuple[System, dict[str, Any]]]] = []
    failed = False
    for k in range(args.rounds):
        order = systems[k % len(systems):] + systems[:k % len(systems)]  # who goes first rotates
        results = []
        for s in order:
            print(f"measuring {s.label}{f' (round {k + 1} of {args.rounds})' if args.rounds > 1 else ''}"
                  " ...", flush=True)
            try:
                results.append((s, {"realtime": realtime(s, args.domain, args),
                                    "lockstep": lockstep(s, args.domain, args)}))
            except (RuntimeError, TimeoutError) as exc:
                print(f"  {s.label} FAILED: {exc}", flush=True)
                failed = True
        results.sort(key=lambda sr: systems.index(sr[0]))
        print(f"\nlive loop benchmark{f', round {k + 1}' if args.rounds > 1 else ''}, "
              f"{os.cpu_count()} cores, load avg {os.getloadavg()} at the end; the targets are for "
              f"a quiet machine")
        if results:
            print_table(results)
        rounds.append(results)
    if args.rounds > 1:
        print_summary(rounds)
    if args.json:
        doc = [{s.label: r for s, r in results} for results in rounds]
        args.json.write_text(json.dumps(doc[0] if args.rounds == 1 else doc, indent=1, default=str))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
