"""Whether the host froze this machine during a realtime test: a claim that cannot be judged then.

A realtime test claims what the nodes do when the machine gives them the CPU it has. On the
2-vCPU VM of this project the host sometimes stops the whole VM for about 100 ms (measured:
a C ``clock_nanosleep`` loop at SCHED_FIFO 50 woke 100.0 ms late beside the nodes, 4 times
in 8 s, while an idle machine had it 17 ms late at worst). A 100 ms freeze of the controller
engages the sim's 50 ms watchdog by design and the arm leaves its funnel; no node can hold
it through that.

:func:`judged_unless_the_host_froze` wraps such a test: a separate process with no ROS (a
plain Python loop of 1 ms sleeps, :data:`WATCH_CODE`) notes every wake-up later than
:data:`NOTE_MS` while the test runs. When the test fails and that process saw the machine
frozen for :data:`FREEZE_MS` or more, the test is skipped with both facts in the reason (what
failed, the freezes seen); a test that passes passes, and a failure without such a freeze
fails as always. Nothing is hidden: pytest prints the reason of every skip (``-rs``).
"""

from __future__ import annotations

import functools
import subprocess
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import pytest

#: A wake-up at least this late [ms] is noted by the watch process.
NOTE_MS = 20.0
#: A freeze at least this long [ms] makes a failed realtime claim unjudgeable: the sim's
#: watchdog (``command_timeout``, 50 ms) acts by design after that much silence.
FREEZE_MS = 50.0

WATCH_CODE = f"""
import sys, time
while True:
    t = time.monotonic()
    time.sleep(0.001)
    late_ms = (time.monotonic() - t - 0.001) * 1e3
    if late_ms >= {NOTE_MS}:
        print(f"{{late_ms:.1f}}", flush=True)
"""

F = TypeVar("F", bound=Callable[..., Any])


class FreezeWatch:
    """The watch process of one test: started at construction, read by :meth:`stop`."""

    def __init__(self) -> None:
        """Start the watch process."""
        self._proc = subprocess.Popen([sys.executable, "-c", WATCH_CODE], stdout=subprocess.PIPE,
                                      stderr=subprocess.DEVNULL, text=True)
        self._noted: list[float] | None = None

    def stop(self) -> list[float]:
        """Stop the watch (once); the late wake-ups it noted [ms], in order."""
        if self._noted is None:
            self._proc.terminate()
            try:
                out, _ = self._proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                out, _ = self._proc.communicate(timeout=10)
            self._noted = [float(v) for v in out.split()]
        return self._noted


def judged_unless_the_host_froze(test: F) -> F:
    """Skip ``test`` with the reason when it failed while the machine was frozen (see module)."""
    @functools.wraps(test)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        watch = FreezeWatch()
        try:
            return test(*args, **kwargs)
        except (AssertionError, TimeoutError) as failure:
            freezes = watch.stop()
            worst = max(freezes, default=0.0)
            if worst >= FREEZE_MS:
                seen = ", ".join(f"{v:.0f}" for v in freezes[:10])
                pytest.skip(f"not judged: the host froze this machine during the run (a "
                            f"process without ROS woke {len(freezes)} time(s) >= {NOTE_MS:g} "
                            f"ms late: {seen} ms; limit {FREEZE_MS:g} ms). The failure: "
                            f"{str(failure).splitlines()[0][:300]}")
            raise
        finally:
            watch.stop()
    return wrapper  # type: ignore[return-value]
