"""Real-time scheduling of the nodes' loop threads (Linux), shared by the sim and the controller.

The nodes run on the default scheduler unless their ``realtime_priority`` parameter asks
for SCHED_FIFO; then only the one thread that runs the loop is raised (the sim's tick, the
controller's executor thread), never the DDS threads: at realtime priority, without time
slicing, a DDS thread busy with discovery for a joining process kept the loop off the CPU.
Where SCHED_FIFO is not permitted the node says so, with how to get it. Both nodes ask
the kernel's PM QoS for a zero CPU wake-up latency where permitted
(:func:`hold_cpu_latency`), and the sim sleeps to its deadlines with :func:`sleep_until`. Nothing here
imports ROS.
"""

from __future__ import annotations

import ctypes
import os
import struct
import threading
import time

NICE_FALLBACK = -10  # nice value tried when SCHED_FIFO is not permitted


def raise_thread_priority(tid: int, priority: int, *, rt_only: bool = False) -> str:
    """Give a thread ``SCHED_FIFO``, else a lower nice value, else leave it.

    Args:
        tid: A Linux thread id (:func:`threading.get_native_id`, :func:`process_thread_ids`).
        priority: The SCHED_FIFO priority, 1-99.
        rt_only: Do not fall back to ``nice NICE_FALLBACK`` when SCHED_FIFO is refused.

    Returns:
        What the thread got, for the log; when SCHED_FIFO was refused, how to permit it.
    """
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO {priority}"
    except (AttributeError, OSError):
        pass
    if rt_only:
        return (f"default scheduling (SCHED_FIFO {priority} not permitted: give the user an "
                f"rtprio limit, e.g. '@realtime - rtprio 98' in /etc/security/limits.conf)")
    try:
        os.setpriority(os.PRIO_PROCESS, tid, NICE_FALLBACK)
        return f"nice {NICE_FALLBACK}"
    except (AttributeError, OSError):
        return "default scheduling"


def process_thread_ids(pid: int | None = None) -> list[int]:
    """The Linux thread ids of process ``pid`` (default: this one, DDS threads included)."""
    try:
        return [int(tid) for tid in os.listdir(f"/proc/{pid or 'self'}/task")]
    except OSError:
        return [threading.get_native_id()] if pid is None else []


def name_os_thread(name: str) -> None:
    """Name the calling thread for ``top -H`` and /proc (Linux; a no-op elsewhere)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(15, name.encode()[:15], 0, 0, 0)  # PR_SET_NAME
    except (OSError, AttributeError):
        pass


def set_timer_slack(nanoseconds: int) -> None:
    """Set the calling thread's timer slack (``PR_SET_TIMERSLACK``) [ns].

    The slack is how late the kernel may wake a sleep to batch wake-ups (default 50 us for
    normal threads; 0 for SCHED_FIFO). Linux only; a no-op elsewhere.
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(29, int(nanoseconds), 0, 0, 0)  # PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        pass


_cpu_latency_fd: int | None = None


def hold_cpu_latency(microseconds: int = 0) -> str:
    """Ask the kernel's PM QoS for a CPU wake-up latency of at most ``microseconds``.

    The request (``/dev/cpu_dma_latency``, as ``cyclictest`` does) holds while this process
    lives: idle CPUs then poll instead of halting. Measured on this 2-vCPU VM (cpuidle
    driver haltpoll): halted vCPUs woke the 1 kHz loop late enough for 1.4-1.6 % deadline
    misses in 10 s on the idle machine; with the request held, a run missed well under 1 %.
    In lockstep, where each step waits for the other process's answer, the request took
    the real-time factor from 1.49x to 2.65x (every step wakes two threads in each process).
    Calling it again keeps the first request.

    Returns:
        What it got, for the log (not held, and why, where the device is not writable).
    """
    global _cpu_latency_fd
    if _cpu_latency_fd is not None:
        return f"cpu_dma_latency held at {microseconds} us"
    try:
        fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
        os.write(fd, struct.pack("i", int(microseconds)))
    except OSError as exc:
        return f"cpu_dma_latency not held ({exc.strerror})"
    _cpu_latency_fd = fd
    return f"cpu_dma_latency held at {microseconds} us"


def sleep_until(deadline_ns: int) -> int:
    """Sleep until ``deadline_ns`` [ns, ``time.monotonic_ns``]; returns the wake-up time [ns].

    No spin: with the PM QoS request of :func:`hold_cpu_latency` held, this VM woke a
    sleeping thread 28 us late at the median, 0.1 ms at p99; spinning the last 50 us took
    the median to 0 and cost the sim 5 % of a core, for no gain in the worst periods (the
    late wake-ups of several ms that remain are the host's, and no spin removes them).
    """
    while (remaining_ns := deadline_ns - time.monotonic_ns()) > 0:
        time.sleep(remaining_ns * 1e-9)
    return time.monotonic_ns()
