"""Real-time scheduling of the node processes (Linux), shared by the sim and the controller.

A 1 kHz loop in Python on a shared machine misses deadlines under the default scheduler
(measured on the 2-vCPU VM: a sleeping thread wakes 90 us p50 / 3.8 ms p99 late under CFS,
40 us / 70 us under SCHED_FIFO). Like ``ros2_control_node``, which asks for SCHED_FIFO for its
control thread and carries on when refused, the nodes ask for SCHED_FIFO and fall back to
``nice`` and then to the default, and say in their log what they got. Nothing here imports ROS.
"""

from __future__ import annotations

import ctypes
import os
import struct
import threading

NICE_FALLBACK = -10  # nice value tried when SCHED_FIFO is not permitted
RT_PRIORITY_IO = 20  # SCHED_FIFO priority of the executor and DDS threads


def raise_thread_priority(tid: int, priority: int, *, rt_only: bool = False) -> str:
    """Give thread ``tid`` (a Linux thread id) ``SCHED_FIFO`` at ``priority`` (1-99), else
    ``nice NICE_FALLBACK`` (unless ``rt_only``), else leave it; returns what it got (for the
    log, with how to get SCHED_FIFO when it was refused)."""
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


def raise_process_priority(pid: int | None = None, priority: int = RT_PRIORITY_IO) -> str:
    """:func:`raise_thread_priority` for every thread of ``pid`` (``chrt -a -f -p``); threads
    it creates later inherit the policy. Returns what the threads got."""
    got = {raise_thread_priority(tid, priority) for tid in process_thread_ids(pid)}
    return ", ".join(sorted(got)) or "no threads found"


def name_os_thread(name: str) -> None:
    """Name the calling thread for ``top -H`` and /proc (Linux; a no-op elsewhere)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(15, name.encode()[:15], 0, 0, 0)  # PR_SET_NAME
    except (OSError, AttributeError):
        pass


def lower_thread_priority(tid: int | None) -> None:
    """Put thread ``tid`` back on the default scheduler (for background work such as the
    feasibility check, which must not compete with the control thread at SCHED_FIFO)."""
    if tid is None:
        return
    try:
        os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass


def set_timer_slack(nanoseconds: int) -> None:
    """The calling thread's timer slack (``PR_SET_TIMERSLACK``): how late the kernel may wake
    a sleep to batch wake-ups (default 50 us for normal threads; 0 for SCHED_FIFO)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(29, int(nanoseconds), 0, 0, 0)  # PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        pass


_cpu_latency_fd: int | None = None


def hold_cpu_latency(microseconds: int = 0) -> str:
    """Ask the kernel's PM QoS for a CPU wake-up latency of at most ``microseconds`` while this
    process lives (``/dev/cpu_dma_latency``, as ``cyclictest`` does): idle CPUs then poll
    instead of halting. Measured on this 2-vCPU VM (cpuidle driver haltpoll): halted vCPUs
    woke the 1 kHz loop late enough for 1.4-1.6 % deadline misses in 10 s on the idle machine;
    with the request held, a run missed well under 1 %. The request ends when the process
    exits. Returns what it got (for the log)."""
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
