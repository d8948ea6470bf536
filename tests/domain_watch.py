"""Who else is on a test's ROS domain: cross-talk between test runs on one machine.

:func:`ros_processes.next_domain_id` hands out 10-59 in each test process; test runs of
other checkouts on the same machine use the same range at the same time, and with localhost
discovery their nodes then talk to this test's (a second sim doubles ``/joint_states``,
another controller answers the states). :class:`DomainWatch` notes every node name seen on
the domain beyond the ones the test started, so that a test can take a domain that is quiet
(:func:`quiet_domain`) and can tell a run that shared its domain from a run that failed.
:func:`quiet_ros_env` is :func:`ros_processes.ros_env` on such a domain, and
:func:`run_alone` runs a scenario on one, again on another when somebody joined it.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

from ros_processes import Probe, RosEnv, next_domain_id

WATCH_NODE = "ppc_domain_watch"
POLL_PERIOD_S = 0.25
SHARED_RETRIES = 3  # run_alone: scenarios run again because another test run joined

T = TypeVar("T")


class DomainWatch:
    """A probe on ``domain_id`` that notes the node names beyond ``expected``.

    Args:
        domain_id: the domain to watch.
        expected: the node names the test starts there (a name twice counts twice).
    """

    def __init__(self, domain_id: int, expected: Iterable[str]) -> None:
        """Join the domain and start looking at its graph."""
        self.domain_id = domain_id
        self.expected = Counter(expected)
        self.expected[WATCH_NODE] += 1
        self.foreign: set[str] = set()
        self.probe = Probe(domain_id, WATCH_NODE)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        while not self._stop.wait(POLL_PERIOD_S):
            self.look()

    def look(self) -> None:
        """Note the foreign node names on the domain now."""
        try:
            names = Counter(name for name, _ns in self.probe.node.get_node_names_and_namespaces())
        except Exception:  # noqa: BLE001 - the probe is closing
            return
        self.foreign.update(n for n, count in names.items() if count > self.expected.get(n, 0))

    def close(self) -> None:
        """Stop watching and leave the domain."""
        self._stop.set()
        self._thread.join(timeout=5)
        self.probe.close()


def quiet_domain(expected: Iterable[str], *, listen_s: float = 1.5, tries: int = 10) -> DomainWatch:
    """A watch on a domain of :func:`next_domain_id` where nobody else was seen for ``listen_s``.

    Raises:
        AssertionError: every domain tried was in use.
    """
    busy: list[str] = []
    for _ in range(tries):
        watch = DomainWatch(next_domain_id(), expected)
        time.sleep(listen_s)
        watch.look()
        if not watch.foreign:
            return watch
        busy.append(f"{watch.domain_id}: {sorted(watch.foreign)}")
        watch.close()
    raise AssertionError(f"no quiet ROS domain in {tries} tries (other test runs on this machine): {busy}")


@contextmanager
def quiet_ros_env(log_dir: Path, expected: Iterable[str]) -> Iterator[tuple[RosEnv, DomainWatch]]:
    """A :class:`RosEnv` on a quiet domain (its probe is the watch's), and the watch.

    Every process started through the env is stopped at the end.
    """
    watch = quiet_domain(expected)
    env = RosEnv(domain_id=watch.domain_id, log_dir=log_dir, probe=watch.probe)
    try:
        yield env, watch
    finally:
        env.stop_all()
        watch.look()
        watch.close()


def run_alone(log_dir: Path, expected: Iterable[str], scenario: Callable[[RosEnv, Path], T]) -> T:
    """``scenario(env, attempt_dir)`` on a quiet domain; on another if somebody joined it.

    A run whose domain another test run joined says nothing, so it is not counted: it is
    printed and run again, at most :data:`SHARED_RETRIES` times.

    Raises:
        AssertionError: every run shared its domain.
    """
    names = list(expected)
    shared: list[str] = []
    for attempt in range(SHARED_RETRIES + 1):
        attempt_dir = log_dir / f"attempt{attempt}"
        attempt_dir.mkdir(parents=True, exist_ok=True)
        with quiet_ros_env(attempt_dir, names) as (env, watch):
            result = scenario(env, attempt_dir)
            watch.look()
        if not watch.foreign:
            for line in shared:
                print(f"not counted, run again: {line}")
            return result
        shared.append(f"domain {watch.domain_id} joined by {sorted(watch.foreign)}")
    raise AssertionError(f"every run shared its ROS domain with another test run: {shared}")
