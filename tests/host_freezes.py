"""The witness of host freezes: whether the machine itself stopped a CPU, in a window of wall time.

A realtime test claims what the nodes do when the machine gives them the CPU it has. On the
2-vCPU VM of this project the host sometimes stops a virtual CPU (measured: a
``clock_nanosleep`` loop at SCHED_FIFO 50 woke 100.0 ms late beside the nodes, 4 times in
8 s; a freeze can hit one vCPU while the other runs on). A freeze of 50 ms or more engages
the sim's watchdog (``command_timeout``) by design; no node can hold its funnel through it.

The witness must see what the test's own load cannot produce. :class:`MachineWatch` runs,
pinned to each CPU, one process without ROS (this file run as a script) that

* sleeps 1 ms in a loop at SCHED_FIFO :data:`WATCH_PRIORITY`, above every priority the nodes
  may ask (``realtime_priority`` is at most 98), so no thread of the nodes, the probe or any
  other user's ordinary process can delay its wake-up; it notes each wake-up at least
  :data:`NOTE_MS` late with its wall time (``time.time_ns``, the clock of DDS's source
  timestamps);
* reads its CPU's steal time from ``/proc/stat`` every :data:`STEAL_SAMPLE_S`: the time the
  hypervisor ran something else while this vCPU had work, which no load inside the guest
  produces.

Where SCHED_FIFO is not permitted the watch runs on the default scheduler and says so
(:attr:`Witnessed.scheduling`); its lateness is then not a witness (the load itself can make
such a thread late), and only steal time counts. :meth:`Witnessed.freezes_between` lists the
freezes witnessed in a window: a FIFO wake-up at least :data:`FREEZE_MS` late, or at least
:data:`STEAL_MS` of steal on one CPU within :data:`STEAL_SPAN_S`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

#: SCHED_FIFO priority of the watch: above the highest the nodes' ``realtime_priority`` may
#: ask (98), so the nodes cannot preempt it; 99 is the highest Linux gives.
WATCH_PRIORITY = 99
#: A wake-up at least this late [ms] is noted by the watch (one 1 kHz period).
NOTE_MS = 1.0
#: A freeze at least this long [ms] can fail a realtime claim: the sim's watchdog
#: (``command_timeout``, 50 ms) acts by design after that much silence of the controller.
FREEZE_MS = 50.0
#: How often the watch reads its CPU's steal time [s].
STEAL_SAMPLE_S = 0.1
#: The span [s] within which steal counts as one freeze: a freeze of FREEZE_MS shows within
#: one or two samples (the watch is stopped with its CPU, so the sample after it is late).
STEAL_SPAN_S = 0.25
#: Steal [ms] on one CPU within STEAL_SPAN_S that counts as a freeze: the host held the vCPU
#: as long as the watchdog tolerates. The background here is about 7 ms/s, at most 20 ms in
#: one sample (measured beside other test runs, 60 s on each CPU).
STEAL_MS = FREEZE_MS
#: /proc/stat counts in USER_HZ ticks; os.sysconf("SC_CLK_TCK") where it is known.
CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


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

    def describe(self) -> str:
        """``cpu 1 woke 100 ms late at <wall s>``."""
        return f"cpu {self.cpu} woke {self.late_ms:.0f} ms late at {self.wall_ns * 1e-9:.3f}"


@dataclass(frozen=True)
class StealSample:
    """The steal time of one CPU between two readings of ``/proc/stat``."""

    cpu: int
    from_ns: int  # the earlier reading [ns, wall]
    to_ns: int  # the later reading [ns, wall]
    steal_ms: float  # steal between them [ms]


@dataclass(frozen=True)
class StealBurst:
    """Steal of at least :data:`STEAL_MS` on one CPU within :data:`STEAL_SPAN_S`."""

    cpu: int
    from_ns: int
    to_ns: int
    steal_ms: float

    def describe(self) -> str:
        """``cpu 0 stolen 100 ms in 0.20 s to <wall s>``."""
        return (f"cpu {self.cpu} stolen {self.steal_ms:.0f} ms in "
                f"{(self.to_ns - self.from_ns) * 1e-9:.2f} s to {self.to_ns * 1e-9:.3f}")


def steal_ticks(stat_text: str) -> dict[int, int]:
    """The steal time of each CPU in the text of ``/proc/stat`` [USER_HZ ticks].

    The ``cpuN`` lines are ``user nice system idle iowait irq softirq steal ...``; steal is the
    8th value (Linux 2.6.11 on). A line with fewer values gives 0 (no steal accounting).

    Raises:
        ValueError: No ``cpuN`` line, or a value that is not an integer.
    """
    out: dict[int, int] = {}
    for line in stat_text.splitlines():
        name, _, rest = line.partition(" ")
        if not name.startswith("cpu") or name == "cpu":
            continue
        values = rest.split()
        out[int(name[3:])] = int(values[7]) if len(values) >= 8 else 0
    if not out:
        raise ValueError(f"no cpuN line in /proc/stat text {stat_text[:200]!r}")
    return out


def steal_bursts(samples: list[StealSample]) -> list[StealBurst]:
    """Runs of consecutive samples of one CPU spanning at most STEAL_SPAN_S with >= STEAL_MS."""
    bursts = []
    for cpu in sorted({s.cpu for s in samples}):
        mine = sorted((s for s in samples if s.cpu == cpu), key=lambda s: s.from_ns)
        for i, first in enumerate(mine):
            total = 0.0
            for last in mine[i:]:
                if last.to_ns - first.from_ns > STEAL_SPAN_S * 1e9 and last is not first:
                    break
                total += last.steal_ms
                if total >= STEAL_MS:
                    bursts.append(StealBurst(cpu, first.from_ns, last.to_ns, total))
                    break
    return bursts


@dataclass(frozen=True)
class Witnessed:
    """What the watch saw over one test: late wake-ups, steal, and how it was scheduled."""

    late: list[LateWakeUp] = field(default_factory=list)
    steal: list[StealSample] = field(default_factory=list)
    fifo: bool = False  # the watch ran at SCHED_FIFO WATCH_PRIORITY on every CPU
    scheduling: str = ""  # what the watch got, for the reason of an excuse

    def late_between(self, t0_ns: int, t1_ns: int, *, late_ms: float) -> list[LateWakeUp]:
        """The wake-ups at least ``late_ms`` late whose lateness overlaps [t0, t1] (wall)."""
        return [w for w in self.late
                if w.late_ms >= late_ms and w.since_ns <= t1_ns and w.wall_ns >= t0_ns]

    def freezes_between(self, t0_ns: int, t1_ns: int) -> list[str]:
        """The freezes witnessed overlapping [t0, t1] (wall [ns]), described; empty: none.

        A wake-up at least FREEZE_MS late counts only when the watch ran at SCHED_FIFO (else
        the load can make it late); steal of at least STEAL_MS within STEAL_SPAN_S always.
        """
        seen = [w.describe() for w in self.late_between(t0_ns, t1_ns, late_ms=FREEZE_MS)
                ] if self.fifo else []
        seen += [b.describe() for b in steal_bursts(self.steal)
                 if b.from_ns <= t1_ns and b.to_ns >= t0_ns]
        return seen


    def worst(self) -> str:
        """The longest wake-up lateness and the most steal within STEAL_SPAN_S, in words."""
        late = max((w.late_ms for w in self.late), default=0.0)
        steal = 0.0
        for cpu in {s.cpu for s in self.steal}:
            mine = sorted((s for s in self.steal if s.cpu == cpu), key=lambda s: s.from_ns)
            for i, first in enumerate(mine):
                steal = max(steal, sum(s.steal_ms for s in mine[i:]
                                       if s.to_ns - first.from_ns <= STEAL_SPAN_S * 1e9))
        return (f"longest wake-up {late:.1f} ms late, most steal {steal:.0f} ms within "
                f"{STEAL_SPAN_S:g} s")


class Watch:
    """What a test is given as its ``machine``: :meth:`stop`, then ask the :class:`Witnessed`."""

    def __init__(self) -> None:
        """Nothing seen yet."""
        self._seen: Witnessed | None = None

    def _collect(self) -> Witnessed:
        raise NotImplementedError

    def stop(self) -> Witnessed:
        """Stop watching (once); what was seen."""
        if self._seen is None:
            self._seen = self._collect()
        return self._seen

    def late_between(self, t0_ns: int, t1_ns: int, *, late_ms: float) -> list[LateWakeUp]:
        """:meth:`Witnessed.late_between` of what was seen (call after :meth:`stop`)."""
        assert self._seen is not None, "stop the watch first"
        return self._seen.late_between(t0_ns, t1_ns, late_ms=late_ms)


class ReplayWatch(Watch):
    """A watch that saw what it is given: a witness for tests of the excuse rule."""

    def __init__(self, seen: Witnessed) -> None:
        """Report ``seen`` when stopped."""
        super().__init__()
        self._given = seen

    def _collect(self) -> Witnessed:
        return self._given


class MachineWatch(Watch):
    """The watch processes of one test, one pinned to each CPU (see module)."""

    def __init__(self) -> None:
        """Start one watch process per CPU this process may run on, and wait until each runs."""
        super().__init__()
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [0]
        self._dir = tempfile.TemporaryDirectory(prefix="host_freezes_")
        self._procs: dict[int, subprocess.Popen[str]] = {}
        self._scheduling: dict[int, str] = {}
        for cpu in cpus:
            self._procs[cpu] = subprocess.Popen(
                [sys.executable, str(Path(__file__).resolve()), str(cpu), self._out(cpu)],
                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        for cpu, proc in self._procs.items():
            assert proc.stdout is not None
            ready = proc.stdout.readline().split(maxsplit=1)  # "ready <scheduling>"
            self._scheduling[cpu] = ready[1].strip() if len(ready) == 2 else "did not start"

    def _out(self, cpu: int) -> str:
        return str(Path(self._dir.name) / f"cpu{cpu}.txt")

    def _collect(self) -> Witnessed:
        late, steal = [], []
        for cpu, proc in self._procs.items():
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
            assert proc.stdout is not None
            proc.stdout.close()
            for line in Path(self._out(cpu)).read_text().splitlines():
                kind, *values = line.split()
                if kind == "late" and len(values) == 2:
                    late.append(LateWakeUp(cpu, int(values[0]), float(values[1])))
                elif kind == "steal" and len(values) == 3:
                    steal.append(StealSample(cpu, int(values[0]), int(values[1]),
                                             int(values[2]) * 1e3 / CLK_TCK))
        self._dir.cleanup()
        fifo = all(s.startswith("SCHED_FIFO") for s in self._scheduling.values())
        scheduling = "; ".join(f"cpu {cpu}: {s}" for cpu, s in sorted(self._scheduling.items()))
        return Witnessed(sorted(late, key=lambda w: w.wall_ns), steal, fifo, scheduling)


def _watch(cpu: int, out_path: str) -> None:
    """The watch process of one CPU (see module); ends with its parent or on SIGTERM."""
    parent = os.getppid()
    os.sched_setaffinity(0, {cpu})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(WATCH_PRIORITY))
        scheduling = f"SCHED_FIFO {WATCH_PRIORITY}"
    except (AttributeError, OSError) as exc:
        scheduling = (f"default scheduler (SCHED_FIFO {WATCH_PRIORITY} not permitted: "
                      f"{exc}; lateness is not a witness, steal is)")
    with open(out_path, "w", buffering=1) as out:  # a file: a full pipe would stop the watch

        def read_steal() -> int | None:
            try:
                with open("/proc/stat") as stat:
                    return steal_ticks(stat.read()).get(cpu)
            except (OSError, ValueError):
                return None

        steal, steal_at = read_steal(), time.time_ns()
        print(f"ready {scheduling}", flush=True)
        next_sample = time.monotonic() + STEAL_SAMPLE_S
        while True:
            t = time.monotonic_ns()
            time.sleep(0.001)
            woke = time.monotonic_ns()
            late_ms = (woke - t - 1_000_000) * 1e-6
            if late_ms >= NOTE_MS:
                out.write(f"late {time.time_ns()} {late_ms:.3f}\n")
            if woke * 1e-9 >= next_sample:
                next_sample = woke * 1e-9 + STEAL_SAMPLE_S
                now_steal, now = read_steal(), time.time_ns()
                if steal is not None and now_steal is not None and now_steal != steal:
                    out.write(f"steal {steal_at} {now} {now_steal - steal}\n")
                steal, steal_at = now_steal, now
                if os.getppid() != parent:
                    return


if __name__ == "__main__":
    _watch(int(sys.argv[1]), sys.argv[2])
