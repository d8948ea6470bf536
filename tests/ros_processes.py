"""The process and DDS fixtures of every test that talks to ROS: one allocator, one starter.

* :func:`next_domain_id` hands out a ROS_DOMAIN_ID from this module's range (10-59), one
  per call, and claims it for this process with a lock file, so that test runs going on
  at the same time on the machine (other checkouts, other users) take different domains
  too; discovery is kept on the host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
  In-process tests pass it to ``rclpy.init(domain_id=...)``.
* :func:`process_env` is the environment of a process on a domain (host-only discovery,
  unbuffered output); every process a test starts gets it.
* :class:`NodeProcess` starts a console script of ``.venv/bin`` (or any executable) with
  its own arguments, then ``--ros-args --params-file ... -p name:=value`` when there are ROS
  arguments, captures its output in a file (searchable with
  :meth:`NodeProcess.wait_for_output`), and stops it: SIGINT, then SIGKILL after a timeout.
* :class:`Probe` is a node in its own :class:`rclpy.context.Context` on the test's domain,
  spun by an executor in a background thread: it records topics, publishes, and calls the
  parameter services and other services exactly as the ros2 CLI would. Every wait has a
  deadline.
* The :func:`ros_env` fixture yields a :class:`RosEnv` (domain id, a probe, a process
  starter, a short-lived Python client runner) and stops everything in teardown.
* :class:`Run` is a realtime run of one preset on a :class:`RosEnv`: the controller with its
  goal (:func:`goal_msg`) pending, then the sim; it reads the funnel diagnostics and the
  sim's status, and asserts the funnel held.
"""

from __future__ import annotations

import collections
import fcntl
import itertools
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.core.wire import interface as wire
from ppc_controller_pkg.ros_glue.qos import profile, publisher_profile
from ppc_sim_pkg.core.scenario import load_scenario
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from realtime_excuse import claim, wall_ns_of_monotonic
from std_msgs.msg import Float64MultiArray

REPO = Path(__file__).resolve().parent.parent
VENV_BIN = REPO / ".venv" / "bin"
CONFIG = REPO / "config"
DOMAIN_RANGE = range(10, 60)
DOMAIN_LOCKS = Path(tempfile.gettempdir()) / "ppc_ros_domain_ids"
"""One lock file per domain id; a process holding its flock has claimed the id."""
DOMAINS_HELD = 4  # claims a process keeps (the newest); a test uses one or two at a time

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

RELIABLE = profile(wire.reliable(1000))
"""Probe subscriptions: reliable, volatile, deep enough that a lagging probe loses nothing."""
LATCHED = publisher_profile(wire.GOAL_POSE, wire.DEMO_NODE)
"""Goal publisher QoS: the demo's (transient local, keep-last 1), which also matches the
controller's volatile goal subscription."""
_FUNNEL_SLICES = diagnostics_layout.field_slices()  # the columns of /ppc/funnel
_SIM_STATUS = {name: i for i, name in enumerate(wire.SIM_STATUS_FIELDS)}  # of /ppc/sim_status

_counter = itertools.count((os.getpid() * 7) % len(DOMAIN_RANGE))
_held: collections.deque[tuple[int, int]] = collections.deque()  # (domain id, lock fd)


def next_domain_id() -> int:
    """A ROS_DOMAIN_ID from :data:`DOMAIN_RANGE` that no other process has claimed.

    Successive calls go round the range from a start that depends on the process id, and
    take the first id whose lock file (in :data:`DOMAIN_LOCKS`) this process can lock,
    skipping the ones it holds itself. The newest :data:`DOMAINS_HELD` claims are kept
    (older ones are released), all of them when the process exits; the node processes a
    test starts do not inherit the locks.

    Returns:
        The domain id. When every id of the range is claimed elsewhere, the next one in
        turn, shared (what happened before claims existed).
    """
    _make_lock_dir()
    first = None
    for _ in range(len(DOMAIN_RANGE)):
        domain = DOMAIN_RANGE[next(_counter) % len(DOMAIN_RANGE)]
        first = domain if first is None else first
        if any(held == domain for held, _ in _held):
            continue  # one of this process's newest: a test may still be using it
        try:  # read-only is enough for flock, and works on another user's lock file
            fd = os.open(DOMAIN_LOCKS / f"{domain}.lock", os.O_CREAT | os.O_RDONLY, 0o644)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held.append((domain, fd))
        while len(_held) > DOMAINS_HELD:
            os.close(_held.popleft()[1])
        return domain
    assert first is not None
    return first


def _make_lock_dir() -> None:
    """Create :data:`DOMAIN_LOCKS`, writable by every user as /tmp is (sticky bit)."""
    try:
        DOMAIN_LOCKS.mkdir()
    except FileExistsError:
        return
    except OSError:
        return  # no claims then: every id is "taken elsewhere" and shared, as before
    try:
        os.chmod(DOMAIN_LOCKS, 0o1777)
    except OSError:
        pass


def process_env(domain_id: int, env: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a process a test starts on ``domain_id``.

    Args:
        domain_id: Its ROS_DOMAIN_ID.
        env: Variables to set on top (they win over the defaults below).

    Returns:
        This process's environment with ROS_DOMAIN_ID, host-only discovery
        (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and unbuffered Python and rcutils
        output, so that what a node prints is in its log as soon as it prints it.
    """
    full = dict(os.environ)
    full.update({"ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                 "PYTHONUNBUFFERED": "1", "RCUTILS_LOGGING_BUFFERED_STREAM": "0"})
    full.update(env or {})
    return full


def wait_until(predicate: Callable[[], bool], timeout: float, what: str,
               period: float = 0.005) -> None:
    """Poll ``predicate`` until true; fail the test naming ``what`` after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(period)


class NodeProcess:
    """One node process started from a ``.venv/bin`` console script."""

    def __init__(self, executable: str | Path, *, domain_id: int, log_path: Path,
                 params_file: str | Path | None = None, params: dict[str, Any] | None = None,
                 extra_args: list[str] | None = None, env: dict[str, str] | None = None,
                 args: list[str] | None = None):
        """Start ``executable [args] --ros-args [--params-file F] [-p name:=value] [extra_args]``.

        Args:
            executable: A console script name of ``.venv/bin``, or a path to any executable.
            domain_id: The ROS_DOMAIN_ID of the process (see :func:`process_env`).
            log_path: The file that receives its stdout and stderr.
            params_file: A ``--params-file`` YAML.
            params: ``-p name:=value`` overrides; bools, lists written as ROS parses them.
            extra_args: ROS arguments after those (``-r`` remappings, ``--log-level``).
            env: Extra environment variables (see :func:`process_env`).
            args: The program's own arguments, before ``--ros-args``; without ROS arguments
                (no params file, params or extra_args) no ``--ros-args`` is added at all.
        """
        exe = Path(executable)
        if not exe.is_absolute():
            exe = VENV_BIN / exe
        self.executable = exe
        ros: list[str] = []
        if params_file is not None:
            ros += ["--params-file", str(params_file)]
        for name, value in (params or {}).items():
            ros += ["-p", f"{name}:={_ros_arg(value)}"]
        ros += extra_args or []
        self.cmd = [str(exe), *(args or []), *(["--ros-args", *ros] if ros else [])]
        self.log_path = log_path
        self._log = open(log_path, "wb")  # closed in stop(): the process writes to it until then
        self.proc = subprocess.Popen(self.cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=process_env(domain_id, env), cwd=str(REPO))

    @property
    def pid(self) -> int:
        """The process id."""
        return self.proc.pid

    def alive(self) -> bool:
        """Whether the process is still running."""
        return self.proc.poll() is None

    def output(self) -> str:
        """Everything the process printed so far."""
        try:
            return self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def wait_for_output(self, pattern: str, timeout: float, *, start: int = 0) -> re.Match[str]:
        """Wait until the output (from character ``start``) matches the regex ``pattern``."""
        regex = re.compile(pattern)
        found: list[re.Match[str]] = []

        def check() -> bool:
            m = regex.search(self.output(), start)
            if m:
                found.append(m)
                return True
            if not self.alive():
                raise AssertionError(f"{self.executable.name} exited ({self.proc.returncode}) "
                                     f"before printing {pattern!r}:\n{self.output()[-3000:]}")
            return False

        try:
            wait_until(check, timeout, f"{pattern!r} in the output of {self.executable.name}",
                       period=0.02)
        except AssertionError as exc:
            raise AssertionError(f"{exc}\n--- output ---\n{self.output()[-3000:]}") from None
        return found[0]

    def interrupt(self) -> None:
        """SIGINT (what Ctrl-C in ``ros2 run`` sends)."""
        self.send_signal(signal.SIGINT)

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` (``signal.SIGTERM``, say) if the process still runs."""
        if self.alive():
            self.proc.send_signal(sig)

    def wait(self, timeout: float) -> int:
        """Wait for the process to exit; its exit code.

        Raises:
            AssertionError: It still runs after ``timeout`` [s] (it is not stopped here).
        """
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.executable.name} still runs {timeout} s later:\n"
                                 f"{self.output()[-3000:]}") from None

    def kill(self) -> None:
        """SIGKILL: the process dies without cleanup (a crash)."""
        if self.alive():
            self.proc.kill()
        self.proc.wait(timeout=10)

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGINT, then SIGKILL after ``timeout`` [s]; returns the exit code."""
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._log.close()
        return self.proc.returncode


def _ros_arg(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_ros_arg(v) for v in value) + "]"
    return str(value)


@dataclass
class Recorder:
    """Messages of one subscription with their wall receive times (time.monotonic)."""

    topic: str
    messages: list[Any] = field(default_factory=list)
    wall: list[float] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def callback(self, msg: Any) -> None:
        """Store ``msg`` with its receive time (the subscription's callback)."""
        now = time.monotonic()
        with self.lock:
            self.messages.append(msg)
            self.wall.append(now)

    def __len__(self) -> int:
        """The number of messages received so far."""
        return len(self.messages)

    def snapshot(self) -> list[Any]:
        """A copy of the messages received so far, oldest first."""
        with self.lock:
            return list(self.messages)

    def last(self) -> Any | None:
        """The newest message, None before any."""
        with self.lock:
            return self.messages[-1] if self.messages else None

    def clear(self) -> None:
        """Forget every message received so far."""
        with self.lock:
            self.messages.clear()
            self.wall.clear()

    def wait_for(self, predicate: Callable[[Any], bool], timeout: float, what: str = "",
                 *, start: int = 0) -> Any:
        """The first message from index ``start`` on that satisfies ``predicate``."""
        found: list[Any] = []
        index = [start]

        def check() -> bool:
            with self.lock:
                msgs = self.messages[index[0]:]
            for msg in msgs:
                index[0] += 1
                if predicate(msg):
                    found.append(msg)
                    return True
            return False

        wait_until(check, timeout, what or f"a matching message on {self.topic}")
        return found[0]

    def wait_count(self, count: int, timeout: float) -> None:
        """Wait until ``count`` messages have arrived; fail after ``timeout`` [s]."""
        wait_until(lambda: len(self) >= count, timeout, f"{count} messages on {self.topic}")


def funnel_rows(msg: Any) -> np.ndarray:
    """The samples (k x N) of one ``/ppc/funnel`` message (``diagnostics_layout.message_rows``)."""
    _, rows = diagnostics_layout.message_rows([(d.label, d.size) for d in msg.layout.dim],
                                              msg.data)
    return rows


@dataclass(frozen=True)
class FunnelSampleMessage:
    """One funnel sample as a message of one sample would carry it (``data``: its N values)."""

    data: list[float]


class FunnelSamples(Recorder):
    """The controller's ``/ppc/funnel`` samples, one entry per sample, not per message.

    A message holds several (``diagnostics_layout.message_rows``); each entry is a
    :class:`FunnelSampleMessage` with the wall time its message arrived; ``batches`` counts
    the messages and the samples each held.
    """

    def __init__(self, topic: str) -> None:
        """No sample yet."""
        super().__init__(topic)
        self.batches: list[int] = []

    def callback(self, msg: Any) -> None:
        """Store each sample of ``msg`` (the subscription's callback)."""
        now = time.monotonic()
        rows = funnel_rows(msg)
        with self.lock:
            self.batches.append(rows.shape[0])
            for row in rows.tolist():
                self.messages.append(FunnelSampleMessage(row))
                self.wall.append(now)


class Probe:
    """A test node in an isolated context on ``domain_id``, spun in a background thread."""

    def __init__(self, domain_id: int, name: str = "ppc_test_probe"):
        """Create the context, the node ``name`` and the executor thread on ``domain_id``."""
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - context shut down under us at teardown
                if not self._running:
                    return
                raise

    def subscribe(self, msg_type: Any, topic: str, qos: QoSProfile = RELIABLE) -> Recorder:
        """Subscribe to ``topic``; the returned :class:`Recorder` collects its messages."""
        rec = Recorder(topic)
        self.node.create_subscription(msg_type, topic, rec.callback, qos)
        return rec

    def subscribe_funnel(self, topic: str = wire.FUNNEL.absolute,
                         qos: QoSProfile = RELIABLE) -> FunnelSamples:
        """Subscribe to the controller's funnel diagnostics, collected sample by sample."""
        rec = FunnelSamples(topic)
        self.node.create_subscription(Float64MultiArray, topic, rec.callback, qos)
        return rec

    def publisher(self, msg_type: Any, topic: str, qos: QoSProfile = RELIABLE) -> Any:
        """A publisher of ``msg_type`` on ``topic`` from the probe's node."""
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = 20.0) -> None:
        """Wait until ``publisher`` has matched ``count`` subscriptions; fail after ``timeout`` [s]."""
        wait_until(lambda: publisher.get_subscription_count() >= count, timeout,
                   f"{count} subscriber(s) on {publisher.topic_name}")

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 20.0) -> None:
        """Wait until ``topic`` has ``count`` publishers in the graph; fail after ``timeout`` [s]."""
        wait_until(lambda: self.node.count_publishers(topic) >= count, timeout,
                   f"{count} publisher(s) on {topic}")

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 20.0) -> Any:
        """Call a service; fail after ``timeout`` [s] (service discovery included)."""
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f"service {name} not available after {timeout} s")
            future = client.call_async(request)
            done = threading.Event()
            future.add_done_callback(lambda _f: done.set())
            if not done.wait(timeout):
                raise AssertionError(f"service {name} did not answer within {timeout} s")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameters(self, node: str, values: dict[str, Any],
                       timeout: float = 20.0) -> list[SetParametersResult]:
        """``ros2 param set`` for each value (one SetParameters request)."""
        req = SetParameters.Request()
        req.parameters = [parameter_msg(k, v) for k, v in values.items()]
        return list(self.call(SetParameters, f"/{node}/set_parameters", req, timeout).results)

    def set_parameters_atomically(self, node: str, values: dict[str, Any],
                                  timeout: float = 20.0) -> SetParametersResult:
        """``ros2 param set`` of all ``values`` at once: one result, all taken or none."""
        req = SetParametersAtomically.Request()
        req.parameters = [parameter_msg(k, v) for k, v in values.items()]
        return self.call(SetParametersAtomically, f"/{node}/set_parameters_atomically", req,
                         timeout).result

    def get_parameters(self, node: str, names: list[str], timeout: float = 20.0) -> dict[str, Any]:
        """``ros2 param get``: name -> (type, value) as Python, e.g. ('double', 0.8)."""
        req = GetParameters.Request()
        req.names = list(names)
        resp = self.call(GetParameters, f"/{node}/get_parameters", req, timeout)
        return {n: parameter_value(v) for n, v in zip(names, resp.values, strict=True)}

    def close(self) -> None:
        """Stop the executor thread, destroy the node and shut the context down."""
        self._running = False
        self._thread.join(timeout=5)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)


def parameter_msg(name: str, value: Any) -> ParameterMsg:
    """The message ``ros2 param set`` sends: int -> INTEGER, float -> DOUBLE, etc."""
    return Parameter(name, value=value).to_parameter_msg()


def parameter_value(value_msg: Any) -> tuple[str, Any]:
    """(type name, Python value) of an ``rcl_interfaces/ParameterValue``."""
    t = value_msg.type
    table = {
        ParameterType.PARAMETER_BOOL: ("bool", value_msg.bool_value),
        ParameterType.PARAMETER_INTEGER: ("integer", value_msg.integer_value),
        ParameterType.PARAMETER_DOUBLE: ("double", value_msg.double_value),
        ParameterType.PARAMETER_STRING: ("string", value_msg.string_value),
        ParameterType.PARAMETER_DOUBLE_ARRAY: ("double_array", list(value_msg.double_array_value)),
        ParameterType.PARAMETER_STRING_ARRAY: ("string_array", list(value_msg.string_array_value)),
        ParameterType.PARAMETER_INTEGER_ARRAY: ("integer_array", list(value_msg.integer_array_value)),
    }
    return table.get(t, ("not_set", None))


@dataclass
class RosEnv:
    """One test's DDS domain: a probe and the node processes it started."""

    domain_id: int
    log_dir: Path
    probe: Probe
    processes: list[NodeProcess] = field(default_factory=list)

    def start(self, executable: str, *, params_file: str | Path | None = None,
              params: dict[str, Any] | None = None, name: str | None = None,
              extra_args: list[str] | None = None, env: dict[str, str] | None = None,
              args: list[str] | None = None) -> NodeProcess:
        """Start a :class:`NodeProcess` on this domain, logged to ``<name>-<n>.log``.

        ``name`` (default: the executable's) labels the log file; the other arguments are
        those of :class:`NodeProcess`. :meth:`stop_all` stops it.
        """
        label = name or Path(executable).name
        log = self.log_dir / f"{label}-{len(self.processes)}.log"
        proc = NodeProcess(executable, domain_id=self.domain_id, log_path=log,
                           params_file=params_file, params=params, extra_args=extra_args, env=env,
                           args=args)
        self.processes.append(proc)
        return proc

    def process_env(self, env: dict[str, str] | None = None) -> dict[str, str]:
        """The environment of a process on this domain (:func:`process_env`)."""
        return process_env(self.domain_id, env)

    def run_python(self, code: str, timeout: float) -> subprocess.CompletedProcess[str]:
        """Run ``python -c code`` on this domain to its end, output captured.

        For short-lived clients (what ``ros2 topic echo --once`` does, say).

        Raises:
            AssertionError: It did not end within ``timeout`` [s] (it is killed first).
        """
        try:
            return subprocess.run([sys.executable, "-c", code], env=self.process_env(),
                                  capture_output=True, text=True, timeout=timeout, cwd=str(REPO))
        except subprocess.TimeoutExpired as exc:
            stderr = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else ""
            raise AssertionError(f"a python -c client did not end within {timeout} s; its "
                                 f"stderr:\n{stderr[-2000:]}") from None

    def stop_all(self) -> None:
        """Stop every process started through :meth:`start`, newest first."""
        for proc in reversed(self.processes):
            proc.stop()


@pytest.fixture
def ros_env(tmp_path: Path) -> Iterator[RosEnv]:
    """A fresh domain with a probe; every process started through it is stopped at teardown."""
    domain = next_domain_id()
    probe = Probe(domain)
    env = RosEnv(domain_id=domain, log_dir=tmp_path, probe=probe)
    try:
        yield env
    finally:
        env.stop_all()
        probe.close()


def goal_msg(goal: Iterable[float], frame: str = "base_link",
             orientation: Iterable[float] = (0.0, 0.0, 0.0, 1.0)) -> PoseStamped:
    """A ``/goal_pose`` message: the position ``goal`` [m] in ``frame``, the given orientation.

    ``orientation`` is the quaternion (x, y, z, w), default the identity.
    """
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in goal)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in orientation)
    return msg


class Run:
    """A realtime run of one preset: controller with the goal pending, then the sim."""

    def __init__(self, env: RosEnv, preset: str, sim_params: dict[str, Any] | None = None):
        """Start ``preset``'s controller, publish its goal, then start the sim in realtime.

        ``sim_params`` are the sim's parameters over the preset's (``-p name:=value``).
        """
        self.yaml = str(CONFIG / preset)
        self.scenario = load_scenario(self.yaml)
        self.env = env
        self.funnel = env.probe.subscribe_funnel()
        self.status = env.probe.subscribe(Float64MultiArray, wire.SIM_STATUS_TOPIC.absolute)
        self.ctrl = env.start("controller_node", params_file=self.yaml)
        pub = env.probe.publisher(PoseStamped, wire.GOAL_POSE.absolute, LATCHED)
        env.probe.wait_for_subscribers(pub, timeout=60)
        pub.publish(goal_msg(self.scenario.goal_position))
        self.ctrl.wait_for_output(r"goal \[.*\] m in 'base_link' accepted", timeout=30)
        self.sim = env.start("sim_node", params_file=self.yaml,
                             params={"mode": "realtime", "wait_for_subscribers": 1,
                                     **(sim_params or {})})
        self.sim.wait_for_output(r"realtime clock started", timeout=60)

    def until(self, t: float, timeout: float = 120.0) -> None:
        """Wait for the controller's diagnostics to reach simulated time ``t`` [s]."""
        self.funnel.wait_for(lambda m: m.data[0] >= t, timeout=timeout,
                             what=f"funnel diagnostics up to t={t} s")

    def rows(self) -> np.ndarray:
        """The controller's diagnostics received so far, one row per answered state."""
        return np.array([m.data for m in self.funnel.snapshot()])

    def assert_funnel_held(self, what: str) -> np.ndarray:
        """Every sample so far inside the funnel, none counted as a violation; the rows.

        Both are timing claims (``realtime_excuse.claim``) at the receive time of the first
        sample outside, or of the first that counts a violation.
        """
        with self.funnel.lock:
            rows = np.array([m.data for m in self.funnel.messages])
            received = np.array(self.funnel.wall)
        err = rows[:, _FUNNEL_SLICES["error"]]
        inside = (err > rows[:, _FUNNEL_SLICES["lower"]]) & (err < rows[:, _FUNNEL_SLICES["upper"]])
        bad = ~inside.all(axis=1)
        # the controller counts every sample it computed, also any the probe did not receive
        counted = rows[:, _FUNNEL_SLICES["violation_count"]][:, 0] > 0
        for failed, message in ((bad, f"{what}: {np.count_nonzero(bad)} samples left the funnel"),
                                (counted, f"{what}: violations counted")):
            first = int(np.argmax(failed))
            claim(not failed.any(), f"{message}, the first at t={rows[first, 0]:.3f} s",
                  at_wall_ns=wall_ns_of_monotonic(float(received[first])))
        return rows

    def last_status(self) -> dict[str, float]:
        """The sim's newest ``ppc/sim_status``, by field name."""
        msg = self.status.wait_for(lambda m: True, timeout=10)
        msg = self.status.last() or msg
        return {name: msg.data[i] for name, i in _SIM_STATUS.items()}

    def summary(self) -> str:
        """One line of the sim's timing numbers, for the test's output."""
        s = self.last_status()
        return (f"sim t={s['t']:.2f} s, misses {s['deadline_misses']:.0f}/{s['steps']:.0f}, "
                f"longest run of misses {s['max_consecutive_misses']:.0f}, latency p50/p99/max "
                f"{s['latency_p50'] * 1e3:.3f}/{s['latency_p99'] * 1e3:.3f}/"
                f"{s['latency_max'] * 1e3:.3f} ms")

    def assert_alive(self) -> None:
        """Both node processes still run."""
        assert self.sim.alive() and self.ctrl.alive()
