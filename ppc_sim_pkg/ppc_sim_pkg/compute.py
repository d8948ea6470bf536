"""Many independent simulations at once, through Dask distributed: a laptop's cores or a cluster.

:class:`Compute` runs a function over a list of items on a Dask cluster and gives the
results back in the order of the items::

    with Compute() as compute:                          # a local cluster of this machine's cores
        rows = compute.map(run_one, tasks)
    with Compute("tcp://10.0.0.5:8786") as compute:     # a cluster started with dask scheduler /
        rows = compute.map(run_one, tasks)              # dask worker: the same code path

* ``scheduler=None`` starts a ``LocalCluster`` of worker *processes*, one thread each (the
  simulations are pure Python and numpy on small arrays: they hold the GIL, so threads would
  run them one at a time), as many as the machine has cores unless ``workers`` says; it is
  closed with the client.
* ``scheduler="tcp://HOST:PORT"`` connects to a running scheduler (``dask scheduler``, then
  ``dask worker tcp://HOST:PORT --nthreads 1`` on each machine); nothing is started or stopped
  there.

The tasks are sent to the workers by pickling: ``fn`` must be a top-level function of an
importable module (this package installed on every worker) and each item plain data (a
preset path, numbers, frozen dataclasses of numbers). A task must not depend on the state of
the worker it lands on: every random draw comes from a seed in its item, so a campaign gives
the same results on one core, on a laptop or on a cluster. An exception in a task is raised
here, with its own type and message.

:class:`LocalDaskProcesses` starts such a cluster on this machine by the same two commands
(a scheduler and worker processes on 127.0.0.1, each its own process group, stopped on
exit): what the tests and ``scripts/bench_offline.py`` use to exercise the ``--scheduler``
path exactly as a user's cluster is reached.

This module imports no ROS and imports Dask only when a :class:`Compute` is opened.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

CONNECT_TIMEOUT_S = 30.0
"""How long connecting to a scheduler, or the local cluster's start, may take [s]."""


def local_cores() -> int:
    """The cores this process may run on (its CPU affinity; at least 1)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not Linux
        return max(os.cpu_count() or 1, 1)


class ComputeError(RuntimeError):
    """The cluster could not be reached or started (the message says which and why)."""


class Compute:
    """A Dask client on a local cluster it starts, or on an existing scheduler.

    Args:
        scheduler: None: a ``LocalCluster`` of this machine's cores (worker processes);
            ``"tcp://HOST:PORT"``: the scheduler of an existing cluster.
        workers: local cluster only: the number of worker processes, >= 1 (default: one
            per core, :func:`local_cores`).
        threads_per_worker: local cluster only: threads of each worker, >= 1 (default 1:
            the simulations hold the GIL).

    Raises:
        ValueError: a ``workers`` or ``threads_per_worker`` below 1, or ``workers`` given
            with a scheduler address (an existing cluster has the workers it has).
    """

    def __init__(self, scheduler: str | None = None, *, workers: int | None = None,
                 threads_per_worker: int = 1):
        """Check the options; the cluster is started (or reached) by :meth:`open`."""
        if workers is not None and (isinstance(workers, bool) or workers < 1):
            raise ValueError(f"workers={workers!r} must be an integer >= 1 (or None: one per core)")
        if isinstance(threads_per_worker, bool) or threads_per_worker < 1:
            raise ValueError(f"threads_per_worker={threads_per_worker!r} must be an integer >= 1")
        if scheduler is not None and workers is not None:
            raise ValueError(f"workers={workers} is for a local cluster: the cluster at "
                             f"{scheduler} has the workers started there (dask worker)")
        self.scheduler = scheduler
        self.workers = local_cores() if workers is None and scheduler is None else workers
        self.threads_per_worker = int(threads_per_worker)
        self._cluster: Any = None
        self._client: Any = None

    # --- the context ----------------------------------------------------------------------
    def open(self) -> Compute:
        """Start the local cluster (or connect to the scheduler) and its client.

        Raises:
            ComputeError: the scheduler does not answer within :data:`CONNECT_TIMEOUT_S`, or
                the local cluster does not start.
        """
        if self._client is not None:
            return self
        from dask.distributed import Client, LocalCluster  # lazily: Dask is a heavy import

        try:
            if self.scheduler is None:
                self._cluster = LocalCluster(  # type: ignore[no-untyped-call]
                    n_workers=self.workers, threads_per_worker=self.threads_per_worker,
                    processes=True, host="127.0.0.1", scheduler_port=0,
                    # no dashboard (bokeh is not installed), its HTTP server on a free port
                    dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                    silence_logs=logging.WARNING, timeout=CONNECT_TIMEOUT_S)
                self._client = Client(self._cluster,  # type: ignore[no-untyped-call]
                                      timeout=CONNECT_TIMEOUT_S)
            else:
                self._client = Client(self.scheduler,  # type: ignore[no-untyped-call]
                                      timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            self.close()
            where = "the local cluster" if self.scheduler is None else f"scheduler {self.scheduler}"
            raise ComputeError(f"{where} did not start or answer within {CONNECT_TIMEOUT_S:g} s: "
                               f"{exc}") from None
        return self

    def close(self) -> None:
        """Close the client, and the local cluster if this object started it."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    def __enter__(self) -> Compute:
        """:meth:`open`."""
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """:meth:`close`."""
        self.close()

    # --- what it runs ---------------------------------------------------------------------
    @property
    def address(self) -> str:
        """The scheduler's address (``tcp://...``); the local cluster's once it runs."""
        if self._client is None:
            return self.scheduler or "(local cluster, not started)"
        return str(self._client.scheduler.address)

    def worker_threads(self) -> int:
        """The threads the cluster's workers have in all: how many tasks run at once."""
        if self._client is None:
            raise RuntimeError("Compute is not open: use it as a context manager")
        info = self._client.scheduler_info(n_workers=-1)
        return int(sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
        """``[fn(item) for item in items]``, run on the cluster; results in the items' order.

        Each call is one task (``pure=False``: two equal items are run twice). The first
        task that raises makes this raise the same exception; the others are cancelled.

        Raises:
            RuntimeError: the object is not open.
        """
        client = self._client
        if client is None:
            raise RuntimeError("Compute is not open: use it as a context manager")
        if not items:
            return []
        futures = client.map(fn, list(items), pure=False)
        try:
            results: list[R] = client.gather(futures)
        except BaseException:
            client.cancel(futures)
            raise
        return results


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that nothing listened on a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((host, 0))
        port: int = probe.getsockname()[1]
        return port


class LocalDaskProcesses:
    """``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, as a user starts them.

    ``with LocalDaskProcesses(workers=2) as cluster:`` gives ``cluster.address``
    (``tcp://127.0.0.1:PORT``, a free port) once every worker has joined; on exit each
    process group is sent SIGTERM, then SIGKILL after ``stop_timeout_s``. The scheduler
    also ends itself after ``idle_timeout_s`` without work, and each worker
    ``death_timeout_s`` after its scheduler is gone, so nothing outlives a crashed caller
    for long.

    Args:
        workers: worker processes, >= 1 (``dask worker --nworkers 1 --nthreads 1`` each).
        start_timeout_s: how long the scheduler and the workers may take to come up [s].
        idle_timeout_s: the scheduler's ``--idle-timeout`` [s].
        death_timeout_s: each worker's ``--death-timeout`` [s].
        stop_timeout_s: how long each process may take to stop after SIGTERM [s].

    Raises:
        ComputeError: the cluster did not come up in time (its processes are stopped).
    """

    def __init__(self, workers: int = 2, *, start_timeout_s: float = 60.0,
                 idle_timeout_s: float = 600.0, death_timeout_s: float = 60.0,
                 stop_timeout_s: float = 10.0):
        """Choose the port; nothing is started before ``__enter__``."""
        if workers < 1:
            raise ValueError(f"workers={workers} must be >= 1")
        self.workers = workers
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.start_timeout_s = start_timeout_s
        self.idle_timeout_s = idle_timeout_s
        self.death_timeout_s = death_timeout_s
        self.stop_timeout_s = stop_timeout_s
        self.processes: list[subprocess.Popen[bytes]] = []

    @staticmethod
    def _dask() -> list[str]:
        """The ``dask`` command of this interpreter's environment."""
        script = Path(sys.executable).with_name("dask")
        return [str(script)] if script.is_file() else [sys.executable, "-m", "dask"]

    def _start(self, args: list[str]) -> None:
        self.processes.append(subprocess.Popen(
            self._dask() + args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True))

    def __enter__(self) -> LocalDaskProcesses:
        """Start the scheduler, then the workers; return once all workers have joined."""
        try:
            self._start(["scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                         "--no-dashboard", "--dashboard-address", "127.0.0.1:0",
                         "--idle-timeout", f"{self.idle_timeout_s:g}s"])
            for _ in range(self.workers):
                self._start(["worker", self.address, "--host", "127.0.0.1", "--nworkers", "1",
                             "--nthreads", "1", "--no-dashboard", "--death-timeout",
                             f"{self.death_timeout_s:g}s"])
            self._wait_for_workers()
        except BaseException:
            self.stop()
            raise
        return self

    def _wait_for_workers(self) -> None:
        from dask.distributed import Client

        deadline = time.monotonic() + self.start_timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ComputeError(f"dask scheduler at {self.address} with {self.workers} "
                                   f"worker(s) did not come up within {self.start_timeout_s:g} s")
            try:
                with Client(self.address, timeout=max(left, 1.0)) as client:  # type: ignore[no-untyped-call]
                    client.wait_for_workers(self.workers, timeout=max(left, 1.0))
                    return
            except (OSError, TimeoutError):
                time.sleep(0.5)

    def stop(self) -> None:
        """SIGTERM each process group, SIGKILL whatever did not end in time."""
        for proc in reversed(self.processes):  # the workers first
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        for proc in self.processes:
            try:
                proc.wait(timeout=self.stop_timeout_s)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait(timeout=self.stop_timeout_s)
        self.processes.clear()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """:meth:`stop`."""
        self.stop()
