#!/usr/bin/env python3
"""The paper's scenario live: sim, controller and recorder over DDS, then the bag's analysis.

The three run as separate processes, each in its own session (a Ctrl-C of the demo stops
them through the demo, in order).

    scripts/demo.py [--case t1|t2|panda|ur5] [--duration S] [--out DIR]
                    [--mode realtime|lockstep] [--domain-id N]

(``make demo CASE=t2 DURATION=4``, ``make demo ROBOT=panda``.) ``t1`` runs
``config/paper_t1_1khz.yaml``, ``t2`` ``config/paper_t2_1khz.yaml`` (rho_inf = 0.01 m, which
a 1 kHz loop holds; the paper's exact rho_inf = 1e-4 m leaves the funnel at about 1.9 s when
sampled at 1 kHz — pass ``--params`` to see it reported); ``panda`` and ``ur5`` the pose
task on a real arm (``config/panda_pose_1khz.yaml``, ``config/ur5_pose_1khz.yaml``: 6-D,
the goal's orientation too).

Steps, each bounded in time:

1. ``ppc-record --subscribe-last /joint_states`` on a private ROS_DOMAIN_ID (discovery on
   localhost), writing ``DIR/bag``;
2. ``controller_node --ros-args --params-file YAML``;
3. the goal of the YAML's ``ppc_scenario`` (position, and orientation for a pose preset)
   published on ``/goal_pose`` in the preset's ``base_frame`` (reliable, transient-local)
   and accepted by the controller *before* the sim starts, so the funnel starts at the
   first state, t = 0 — the paper's scenario;
4. ``sim_node --ros-args --params-file YAML -p mode:=MODE -p wait_for_subscribers:=2`` until
   DURATION s of simulated time (progress from ``/ppc/sim_status``). The sim publishes its
   first state once the controller and the recorder subscribe to its joint states, and the
   recorder subscribes to them only once it has matched every other topic it records
   (``/torque_command``, ``/ppc/funnel``, ``/clock``): the bag holds every topic from t = 0;
5. sim, controller and recorder stopped (SIGINT, then SIGKILL after a timeout); the bag
   analysed (:mod:`ppc_sim_pkg.analysis`): the table printed, the figures written to
   ``DIR/figures``.

Every process started is stopped on exit, also on Ctrl-C. Exit code: 0 the funnel held,
1 it was violated (the table says where), 2 bad input, 3 a process failed.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BIN = REPO / ".venv" / "bin"
CASES = {"t1": REPO / "config" / "paper_t1_1khz.yaml", "t2": REPO / "config" / "paper_t2_1khz.yaml",
         "panda": REPO / "config" / "panda_pose_1khz.yaml", "ur5": REPO / "config" / "ur5_pose_1khz.yaml"}
DEFAULT_DOMAIN_ID = 88  # private: away from the default 0 and the test suites' ranges

START_TIMEOUT_S = 60.0  # [s] wall, for each process to come up / be discovered
STOP_TIMEOUT_S = 15.0  # [s] wall, SIGINT -> SIGKILL


class DemoError(Exception):
    """A step that failed; the message says which."""


class Proc:
    """A child process with its output in a log file; stopped SIGINT, then SIGKILL."""

    def __init__(self, name: str, cmd: list[str], env: dict[str, str], log_dir: Path) -> None:
        """Start ``cmd`` as ``name``, its output into ``log_dir/name.log``."""
        self.name = name
        self.log = log_dir / f"{name}.log"
        self._fh = self.log.open("wb")
        self.proc = subprocess.Popen(cmd, stdout=self._fh, stderr=subprocess.STDOUT, env=env,
                                     cwd=REPO, start_new_session=True)

    def output(self) -> str:
        """Everything the process printed so far."""
        return self.log.read_text(errors="replace")

    def alive(self) -> bool:
        """The process runs."""
        return self.proc.poll() is None

    def wait_for(self, pattern: str, timeout: float) -> None:
        """Wait until the output matches ``pattern``; DemoError after ``timeout`` [s] or an exit."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while not regex.search(self.output()):
            if not self.alive():
                raise DemoError(f"{self.name} exited ({self.proc.returncode}) before {pattern!r}; "
                                f"see {self.log}")
            if time.monotonic() > deadline:
                raise DemoError(f"{self.name}: no {pattern!r} within {timeout:g} s; see {self.log}")
            time.sleep(0.05)

    def stop(self) -> int | None:
        """SIGINT, then SIGKILL after STOP_TIMEOUT_S; the exit code."""
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                print(f"  {self.name} ignored SIGINT for {STOP_TIMEOUT_S:g} s: SIGKILL", flush=True)
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._fh.close()
        return self.proc.returncode


class Watcher:
    """A node in its own context: publishes the goal, follows ``/ppc/sim_status``."""

    def __init__(self, domain_id: int) -> None:
        """Join ``domain_id`` with a goal publisher and a sim-status subscription."""
        import rclpy
        from ppc_controller_pkg.core.wire import interface as wire
        from ppc_controller_pkg.ros_glue.qos import publisher_profile, subscriber_profile
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Float64MultiArray

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(wire.DEMO_NODE, context=self.context)
        self.status: list[float] = []
        self.lock = threading.Lock()
        status = wire.SIM_STATUS_TOPIC
        self.node.create_subscription(Float64MultiArray, status.absolute, self._on_status,
                                      subscriber_profile(status, wire.DEMO_NODE))
        from geometry_msgs.msg import PoseStamped

        self.goal_topic = wire.GOAL_POSE.absolute
        self.goal_pub = self.node.create_publisher(
            PoseStamped, self.goal_topic, publisher_profile(wire.GOAL_POSE, wire.DEMO_NODE))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._run = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._run and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - context shut down at close
                return

    def _on_status(self, msg: object) -> None:
        with self.lock:
            self.status = list(msg.data)  # type: ignore[attr-defined]

    def last_status(self) -> list[float]:
        """The latest ``/ppc/sim_status`` data (empty before the first)."""
        with self.lock:
            return list(self.status)

    def goal_reaches(self, *nodes: str) -> bool:
        """The goal publisher matched every ``/goal_pose`` subscription, those of ``nodes`` among them.

        Counting matches alone is not enough: a recorder that adapts its subscription to the
        publisher's QoS holds two for a moment, which made two without the controller.
        """
        endpoints = self.node.get_subscriptions_info_by_topic(self.goal_topic)
        names = {e.node_name for e in endpoints}
        return (all(n in names for n in nodes)
                and self.goal_pub.get_subscription_count() >= len(endpoints))

    def publish_goal(self, position: tuple[float, ...], orientation: tuple[float, ...],
                     frame: str) -> None:
        """Publish the goal: position [m] and orientation (x, y, z, w; none: identity) in ``frame``.

        Transient local: the controller gets it when it joins.
        """
        from geometry_msgs.msg import PoseStamped

        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = orientation or (0.0, 0.0, 0.0, 1.0)
        self.goal_pub.publish(msg)

    def close(self) -> None:
        """Stop spinning and leave the domain."""
        self._run = False
        self._thread.join(timeout=5)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def wait_until(pred: object, timeout: float, what: str) -> None:
    """Poll ``pred`` until true; DemoError naming ``what`` after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not pred():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise DemoError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.05)


def run_demo(params: Path, duration: float, out: Path, mode: str, domain_id: int) -> int:
    """The five steps of the module docstring; the exit code."""
    from ppc_sim_pkg.analysis import BagError, load_run
    from ppc_sim_pkg.analysis.metrics import analyze_run
    from ppc_sim_pkg.analysis.plots import write_plots
    from ppc_sim_pkg.analyze import format_table
    from ppc_sim_pkg.bags.topics import JOINT_STATES
    from ppc_sim_pkg.core.scenario import load_scenario

    scenario = load_scenario(params)
    goal = scenario.goal_position
    out.mkdir(parents=True, exist_ok=True)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    bag = out / "bag"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0")
    how = ("wall-clock 1 kHz tick" if mode == "realtime"
           else "deterministic: each step waits for its command; --mode realtime for the wall clock")
    print(f"demo: {params.name}, {duration:g} s of simulated time, sim mode {mode} ({how}), "
          f"ROS_DOMAIN_ID={domain_id}", flush=True)
    turn = (f", orientation {list(scenario.goal_orientation)} (x, y, z, w)"
            if scenario.goal_orientation else "")
    print(f"demo: goal X_d = {list(goal)} m{turn} (ppc_scenario of {params.name})", flush=True)
    procs: list[Proc] = []
    watcher: Watcher | None = None
    status: list[float] = []
    ran = False
    try:
        rec = Proc("recorder", [str(BIN / "ppc-record"), "-o", str(bag), "--overwrite",
                                "--subscribe-last", JOINT_STATES], env, logs)
        procs.append(rec)
        rec.wait_for(r"ppc-record: recording", START_TIMEOUT_S)
        print(f"  [1/5] recorder up, writing {bag}", flush=True)
        ctrl = Proc("controller", [str(BIN / "controller_node"), "--ros-args", "--params-file",
                                   str(params)], env, logs)
        procs.append(ctrl)
        watcher = Watcher(domain_id)
        wait_until(lambda: watcher.goal_reaches("ppc_controller", "ppc_recorder"), START_TIMEOUT_S,
                   "the controller and the recorder on /goal_pose")
        print("  [2/5] controller up", flush=True)
        watcher.publish_goal(goal, scenario.goal_orientation, scenario.controller_node.base_frame)
        ctrl.wait_for(r"goal .* accepted", START_TIMEOUT_S)
        print("  [3/5] goal accepted by the controller before the first state: funnel from t = 0",
              flush=True)
        # wait_for_subscribers:=2 (the controller and the recorder): the first state is published
        # only once both subscribe, and the recorder subscribes last to the joint states.
        sim = Proc("sim", [str(BIN / "sim_node"), "--ros-args", "--params-file", str(params),
                           "-p", f"mode:={mode}", "-p", "wait_for_subscribers:=2"], env, logs)
        procs.append(sim)
        t_wall0 = time.monotonic()
        last_print = 0.0
        deadline = t_wall0 + START_TIMEOUT_S + 20.0 * duration
        while True:
            status = watcher.last_status()
            t_sim = status[0] if status else 0.0
            if t_sim >= duration:
                break
            if not sim.alive() or not ctrl.alive():
                dead = sim if not sim.alive() else ctrl
                raise DemoError(f"{dead.name} exited ({dead.proc.returncode}); see {dead.log}")
            now = time.monotonic()
            if now > deadline:
                raise DemoError(f"simulated time reached only {t_sim:.3f} s of {duration:g} s "
                                f"after {now - t_wall0:.0f} s; see {logs}")
            if now - last_print >= 1.0 and status:
                print(f"  [4/5] t_sim = {t_sim:6.3f} / {duration:g} s, wall {now - t_wall0:5.1f} s, "
                      f"deadline misses {status[2]:.0f}", flush=True)
                last_print = now
            time.sleep(0.05)
        wall = time.monotonic() - t_wall0
        print(f"  [4/5] t_sim = {status[0]:.3f} s reached after {wall:.1f} s wall "
              f"(steps {status[1]:.0f}, deadline misses {status[2]:.0f}, rejected commands "
              f"{status[4]:.0f}, saturated {status[5]:.0f})", flush=True)
        ran = True
    except DemoError as exc:
        print(f"demo: error: {exc}", file=sys.stderr, flush=True)
        return 3
    finally:
        # Sim first, then the controller; the recorder too unless the run completed (then it
        # is stopped below, last, so that it has everything the others published).
        for p in reversed(procs):
            if p.name != "recorder" or not ran:
                p.stop()
        if watcher is not None:
            watcher.close()
    code = rec.stop()  # last: the sim and the controller delivered everything before they exited
    print(f"  [5/5] processes stopped; recorder exit {code}: "
          f"{rec.output().strip().splitlines()[-1] if rec.output().strip() else ''}", flush=True)
    try:
        run = load_run(bag)
    except BagError as exc:
        print(f"demo: error: {exc}", file=sys.stderr)
        return 3
    metrics = analyze_run(run)
    print(format_table(metrics, title="recorded run"))
    figures = write_plots(run, out / "figures", goal=metrics.analysed_segment)
    print("figures: " + ", ".join(str(p) for p in figures))
    print(f"bag: {bag}  (ppc-analyze {bag} --plots DIR to redo the analysis); logs: {logs}")
    return 0 if metrics.all_segments_held else 1


def main(argv: list[str] | None = None) -> int:
    """Parse the command line and run the demo; the exit code."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--case", choices=sorted(CASES), default="t1",
                        help="t1: config/paper_t1_1khz.yaml, t2: config/paper_t2_1khz.yaml, panda: "
                             "config/panda_pose_1khz.yaml, ur5: config/ur5_pose_1khz.yaml")
    parser.add_argument("--params", type=Path, default=None, help="another params YAML (overrides --case)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "demo", help="output directory")
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default="lockstep",
                        help="sim mode (default lockstep: deterministic, reproduces ppc-simulate "
                             "and does not depend on the machine's load; realtime: the wall-clock "
                             "1 kHz tick, which needs free cores)")
    parser.add_argument("--domain-id", type=int,
                        default=int(os.environ.get("PPC_DEMO_DOMAIN_ID", DEFAULT_DOMAIN_ID)),
                        help=f"private ROS_DOMAIN_ID (default {DEFAULT_DOMAIN_ID} or $PPC_DEMO_DOMAIN_ID)")
    opts = parser.parse_args(argv)
    params = opts.params or CASES[opts.case]
    if not params.is_file():
        print(f"demo: error: params file {params} does not exist", file=sys.stderr)
        return 2
    if not opts.duration > 0.0:
        print(f"demo: error: --duration={opts.duration} must be > 0", file=sys.stderr)
        return 2
    if not 0 <= opts.domain_id <= 232:
        print(f"demo: error: --domain-id={opts.domain_id} must be in 0..232", file=sys.stderr)
        return 2
    try:
        return run_demo(params.resolve(), opts.duration, opts.out.resolve(), opts.mode, opts.domain_id)
    except KeyboardInterrupt:
        print("demo: interrupted; every process started was stopped", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
