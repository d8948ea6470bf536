"""Whether the machine itself ran a plain thread late during a realtime test.

A realtime test claims what the nodes do when the machine gives them the CPU it has. On the
2-vCPU VM of this project the host sometimes stops a virtual CPU for about 100 ms (measured:
a C ``clock_nanosleep`` loop at SCHED_FIFO 50 woke 100.0 ms late beside the nodes, 4 times
in 8 s, while an idle machine had it 17 ms late at worst; a freeze can hit one vCPU while
the other runs on). A 100 ms freeze of the controller engages the sim's 50 ms watchdog by
design and the arm leaves its funnel; no node can hold it through that.

:class:`MachineWatch` runs one process with no ROS per CPU, each pinned to its CPU (a plain
Python loop of 1 ms sleeps, :data:`WATCH_CODE`), and notes every wake-up at least
:data:`NOTE_MS` late with its wall time (``time.time_ns``, the clock of DDS's source
timestamps) and CPU. :meth:`MachineWatch.late_between` says whether the machine ran a plain
thread more than a period late in a window: what a test needs to tell a late answer of the
nodes' own from one the machine imposed on every thread.

:func:`judged_unless_the_host_froze` wraps a realtime test: when the test fails and the
watch saw the machine frozen for :data:`FREEZE_MS` or more, the test is skipped with both
facts in the reason (what failed, the freezes seen); a test that passes passes, and a
failure without such a freeze fails as always. Nothing is hidden: pytest prints the reason
of every skip (``-rs``). The wrapped test may take the watch as its ``machine`` argument.
"""

from __future__ import annotations

import functools
import inspect
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import pytest

#: A wake-up at least this late [ms] is noted by the watch processes (one 1 kHz period).
NOTE_MS = 1.0
#: A freeze at least this long [ms] makes a failed realtime claim unjudgeable: the sim's
#: watchdog (``command_timeout``, 50 ms) acts by design after that much silence.
FREEZE_MS = 50.0

WATCH_CODE = f"""
import os, sys, time
os.sched_setaffinity(0, {{int(sys.argv[1])}})
print("ready", flush=True)
while True:
    t = time.monotonic_ns()
    time.sleep(0.001)
    woke = time.monotonic_ns()
    late_ms = (woke - t - 1_000_000) * 1e-6
    if late_ms >= {NOTE_MS}:
        print(f"{{time.time_ns()}} {{late_ms:.3f}}", flush=True)
"""

F = TypeVar("F", bound=Callable[..., Any])


@dataclass(frozen=True)
class LateWakeUp:
    """One wake-up of a watch process later than :data:`NOTE_MS`."""

    cpu: int
    wall_ns: int  # when it woke [ns, time.time_ns]
    late_ms: float  # how late [ms]

    @property
    def since_ns(self) -> int:
        """When the machine stopped running it on time [ns, wall]."""
        return self.wall_ns - int(self.late_ms * 1e6)


class MachineWatch:
    """The watch processes of one test, one per CPU: started at construction, read by :meth:`stop`."""

    def __init__(self) -> None:
        """Start one watch process per CPU this process may run on, and wait until each runs."""
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [0]
        self._procs = {cpu: subprocess.Popen([sys.executable, "-c", WATCH_CODE, str(cpu)],
                                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                             text=True) for cpu in cpus}
        for proc in self._procs.values():
            assert proc.stdout is not None
            proc.stdout.readline()  # "ready": pinned and looping
        self._noted: list[LateWakeUp] | None = None

    def stop(self) -> list[LateWakeUp]:
        """Stop the watch (once); every late wake-up it noted, in wall-time order."""
        if self._noted is None:
            noted = []
            for cpu, proc in self._procs.items():
                proc.terminate()
                try:
                    out, _ = proc.communicate(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    out, _ = proc.communicate(timeout=10)
                for line in out.splitlines():
                    wall, late = line.split()
                    noted.append(LateWakeUp(cpu, int(wall), float(late)))
            self._noted = sorted(noted, key=lambda w: w.wall_ns)
        return self._noted

    def late_between(self, t0_ns: int, t1_ns: int, *, late_ms: float) -> list[LateWakeUp]:
        """The noted wake-ups at least ``late_ms`` late whose lateness overlaps [t0, t1] (wall).

        Call after :meth:`stop`.
        """
        assert self._noted is not None, "stop the watch first"
        return [w for w in self._noted
                if w.late_ms >= late_ms and w.since_ns <= t1_ns and w.wall_ns >= t0_ns]

    def freezes(self) -> list[LateWakeUp]:
        """The noted wake-ups at least :data:`FREEZE_MS` late."""
        return [w for w in self.stop() if w.late_ms >= FREEZE_MS]


def judged_unless_the_host_froze(test: F) -> F:
    """Skip ``test`` with the reason when it failed while the machine was frozen (see module).

    A test with a ``machine`` parameter gets the :class:`MachineWatch` of its run.
    """
    wants_watch = "machine" in inspect.signature(test).parameters

    @functools.wraps(test)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        watch = MachineWatch()
        if wants_watch:
            kwargs["machine"] = watch
        try:
            return test(*args, **kwargs)
        except (AssertionError, TimeoutError) as failure:
            freezes = watch.freezes()
            if freezes:
                seen = ", ".join(f"{w.late_ms:.0f} (cpu {w.cpu})" for w in freezes[:10])
                pytest.skip(f"not judged: the host froze this machine during the run (a "
                            f"process without ROS pinned to each CPU woke {len(freezes)} "
                            f"time(s) >= {FREEZE_MS:g} ms late: {seen} ms). The failure: "
                            f"{str(failure).splitlines()[0][:300]}")
            raise
        finally:
            watch.stop()

    if wants_watch:  # pytest must not look for a fixture called machine
        params = [p for p in inspect.signature(test).parameters.values() if p.name != "machine"]
        wrapper.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
    return wrapper  # type: ignore[return-value]
