"""The sampled-data check in a separate process, so that it never holds the control loop.

A check (:func:`run_check`) takes 30-100 ms of numpy and Pinocchio. Run in a thread of the
controller it competes with the state callback for the GIL and delays control periods; run
here, in a child process started with ``spawn`` (a fresh interpreter: nothing of the parent's
DDS threads is inherited) and at a lower CPU priority (``nice`` +10), it costs the loop only
the pickling of a request and a poll.

Protocol: the child says :data:`READY` once it has imported and built its model (the
constructor waits for it, so the imports never overlap the first control periods);
:meth:`CheckWorker.submit` hands a :class:`CheckRequest` over; the child answers each with
``(request, report or None, error text)``; :meth:`CheckWorker.take` returns an answer
without blocking. One request is with the child at a time and the latest one waits behind
it (a burst of 200 parameter changes filled the pipe and blocked the control thread on it);
the caller drops outdated verdicts by their generation. A child that died is started again
at the next request. The child is born with SIGINT blocked: a Ctrl-C goes to the terminal's
whole process group, and the child's end is its parent's to decide (:meth:`CheckWorker.stop`),
so a check under way is never cut by a ``KeyboardInterrupt`` traceback.
Nothing here imports ROS.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections import deque
from collections.abc import Callable
from multiprocessing import resource_tracker
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from .core.check.feasibility_request import CheckRequest, run_check
from .core.check.sampled_feasibility import FeasibilityReport
from .core.model.robot_model import RobotModel

WORKER_NICE = 10  # the child's nice increment: it yields the CPU to the control loop
STOP_TIMEOUT_S = 2.0  # stop() waits this long for the child, then terminates it [s]
READY_TIMEOUT_S = 60.0  # the constructor waits this long for the child's imports [s]
READY = "ready"  # the child's first message, once its imports and model are done

CheckResult = tuple[CheckRequest, FeasibilityReport | None, str]


def _serve(conn: Connection, urdf_path: str | None, ee_frame: str,
           joint_names: tuple[str, ...] | None, base_frame: str | None,
           robot_description: str | None = None) -> None:
    """The child's loop: one answer per request until None or the pipe closes."""
    try:  # never the parent's realtime priority (spawn inherits the policy), then nice
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    try:
        os.nice(WORKER_NICE)
    except OSError:
        pass
    model = RobotModel(urdf_path, ee_frame=ee_frame, joint_names=joint_names,
                       base_frame=base_frame, robot_description=robot_description)
    try:
        conn.send(READY)
    except (OSError, ValueError):
        return
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError, KeyboardInterrupt):
            return
        if request is None:
            return
        try:
            result: CheckResult = (request, run_check(model, request), "")
        except Exception as exc:  # noqa: BLE001 - reported by the node, the child lives on
            result = (request, None, f"{type(exc).__name__}: {exc}")
        try:
            conn.send(result)
        except (OSError, ValueError):
            return


class CheckWorker:
    """The child process that runs the checks, with its own ``RobotModel``."""

    def __init__(self, urdf_path: str | Path | None, ee_frame: str, *,
                 joint_names: tuple[str, ...] | None = None, base_frame: str | None = None,
                 robot_description: str | None = None):
        """Start the child and wait (up to READY_TIMEOUT_S) until it has built its model.

        The child builds ``RobotModel(urdf_path, ee_frame=..., joint_names=...,
        base_frame=...)``: give the arguments the controller's model was built with, so that
        both have the same joints (the others locked) in the same order.

        Args:
            urdf_path: the URDF of the arm (None: the shipped one).
            ee_frame: the end-effector frame.
            joint_names: the actuated joints in the URDF's chain order (None: every movable
                joint).
            base_frame: the base frame, checked as the controller's model checks it.
            robot_description: the URDF text instead of a file (then ``urdf_path`` is None).

        ``ready`` says whether the child reported :data:`READY` in time.
        """
        self._args = (str(urdf_path) if urdf_path else None, ee_frame,
                      tuple(joint_names) if joint_names is not None else None, base_frame,
                      robot_description)
        self._ctx = multiprocessing.get_context("spawn")
        self._conn: Connection | None = None
        self._process: Any = None
        self._stash: deque[CheckResult] = deque()  # answers that arrived during wait()
        self._in_flight = False  # a request is with the child
        self._queued: CheckRequest | None = None  # the latest request waiting behind it
        self.restarts = 0
        self._start()
        # The child's imports (numpy, Pinocchio: 1-3 s of CPU) are done before the node
        # serves any state, so that they never compete with the first control periods.
        self.ready = self._wait_ready(READY_TIMEOUT_S)

    def _start(self) -> None:
        parent, child = self._ctx.Pipe()
        process = self._ctx.Process(target=_serve, args=(child, *self._args),
                                    name="ppc_feasibility", daemon=True)
        # The spawned interpreter inherits this thread's signal mask; a SIGINT that arrives
        # meanwhile stays pending for the parent (or goes to one of its other threads). The
        # first start also starts multiprocessing's resource tracker, which unblocks SIGINT
        # in this thread when it is up: start it before.
        resource_tracker.ensure_running()
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            process.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        child.close()
        self._conn, self._process = parent, process

    def _wait_ready(self, timeout: float) -> bool:
        conn = self._conn
        try:
            return conn is not None and conn.poll(timeout) and conn.recv() == READY
        except (EOFError, OSError):
            return False

    @property
    def alive(self) -> bool:
        """The child runs."""
        return self._process is not None and self._process.is_alive()

    def submit(self, request: CheckRequest) -> None:
        """Ask for ``request``'s verdict without ever blocking.

        One request is with the child at a time, and a request submitted meanwhile replaces
        the one waiting behind it (a burst of changes or goals is checked once, for its last
        state). A dead child is started again first.
        """
        if not self.alive:
            self.restarts += 1
            self._in_flight = False
            self._start()
            self.ready = self._wait_ready(READY_TIMEOUT_S)
        if self._in_flight:
            self._queued = request
            return
        self._send(request)

    def _send(self, request: CheckRequest) -> None:
        assert self._conn is not None
        self._conn.send(request)  # one small request into an empty pipe: never blocks
        self._in_flight = True

    def _receive(self, timeout: float) -> CheckResult | None:
        """One answer from the child within ``timeout`` [s] (0: a poll).

        Once an answer is in, the request waiting behind it goes out.

        Returns:
            The answer; None when there is none yet or the pipe broke.
        """
        conn = self._conn
        if conn is None:
            return None
        try:
            if not conn.poll(timeout):
                return None
            result: CheckResult = conn.recv()
        except (EOFError, OSError):
            self._in_flight = False
            return None
        self._in_flight = False
        queued, self._queued = self._queued, None
        if queued is not None:
            self._send(queued)
        return result

    def take(self) -> CheckResult | None:
        """The next finished answer, or None at once when there is none."""
        if self._stash:
            return self._stash.popleft()
        return self._receive(0.0)

    def wait(self, generation: int, timeout: float, idle: Callable[[], None]) -> CheckResult | None:
        """Block until the answer of ``generation`` arrives.

        Args:
            generation: The :attr:`CheckRequest.generation` to wait for.
            timeout: The longest wait [s].
            idle: Called about every 0.5 ms meanwhile (the node serves its callbacks).

        Returns:
            That answer; None after ``timeout`` or if the child died. Other answers that
            arrive meanwhile are kept for :meth:`take`.
        """
        deadline = time.monotonic() + timeout
        while self._conn is not None and time.monotonic() < deadline:
            result = self._receive(0.0005)
            if result is not None:
                if result[0].generation == generation:
                    return result
                self._stash.append(result)
                continue
            if not self.alive:
                return None
            idle()
        return None

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> None:
        """Ask the child to end, wait for it, terminate it if it does not."""
        conn, process = self._conn, self._process
        self._conn = None
        if conn is not None:
            try:
                conn.send(None)
            except (OSError, ValueError):
                pass
            conn.close()
        if process is not None:
            process.join(timeout)
            if process.is_alive():
                process.terminate()
                process.join(timeout)
