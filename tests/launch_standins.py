"""The launch file read without ``launch`` (not installable here), and its processes started.

:func:`load_launch_description` runs ``ppc_demo.launch.py`` against stand-ins of the
``launch``/``launch_ros`` classes it uses, which record their arguments; :func:`resolve`
performs a substitution the way launch does (a list is concatenated, ``FindPackageShare`` is
``share/<pkg>``). :func:`launched_processes` turns the description into the command lines
``ros2 launch`` would run, and :func:`start_launched` starts them with
:class:`~ros_processes.NodeProcess`, all in one process group as a terminal's job: the shell
(or ``ros2 launch``) and its children, which a Ctrl-C reaches at once.
:func:`ctrl_c_under_launch` then stops them the way ``ros2 launch`` does on Ctrl-C.
Reading the launch file imports nothing of ROS (the core tier uses it).
"""

from __future__ import annotations

import os
import runpy
import signal
import sys
import time
import types
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # reading the launch file needs no ROS; starting its processes does
    from ros_processes import NodeProcess, RosEnv

REPO = Path(__file__).resolve().parent.parent
LAUNCH_FILE = REPO / "ppc_sim_pkg" / "launch" / "ppc_demo.launch.py"
CONTROLLER_LAUNCH_FILE = REPO / "ppc_controller_pkg" / "launch" / "controller.launch.py"
EXEC_IN_GROUP = Path(__file__).with_name("exec_in_process_group.py")

#: ``ros2 launch``: SIGTERM this long after its SIGINT to a process still running, SIGKILL as long after.
LAUNCH_SIGTERM_TIMEOUT_S = 5.0
LAUNCH_SIGKILL_TIMEOUT_S = 5.0


class Recorded:
    """A stand-in launch entity: keeps its positional and keyword arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """Keep the arguments."""
        self.args = args
        self.kwargs = kwargs


class LaunchDescription(Recorded):
    """Stand-in of ``launch.LaunchDescription``."""


class DeclareLaunchArgument(Recorded):
    """Stand-in of ``launch.actions.DeclareLaunchArgument``."""


class Node(Recorded):
    """Stand-in of ``launch_ros.actions.Node``."""


class LaunchConfiguration(Recorded):
    """Stand-in of ``launch.substitutions.LaunchConfiguration``."""


class FindPackageShare(Recorded):
    """Stand-in of ``launch_ros.substitutions.FindPackageShare``."""


class ParameterValue(Recorded):
    """Stand-in of ``launch_ros.parameter_descriptions.ParameterValue``."""


@contextmanager
def _standin_modules() -> Iterator[None]:
    fakes = {
        "launch": {"LaunchDescription": LaunchDescription},
        "launch.actions": {"DeclareLaunchArgument": DeclareLaunchArgument},
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration},
        "launch_ros": {},
        "launch_ros.actions": {"Node": Node},
        "launch_ros.substitutions": {"FindPackageShare": FindPackageShare},
        "launch_ros.parameter_descriptions": {"ParameterValue": ParameterValue},
    }
    saved = {name: sys.modules.get(name) for name in fakes}
    try:
        for name, attrs in fakes.items():
            module = types.ModuleType(name)
            module.__dict__.update(attrs)
            sys.modules[name] = module
        yield
    finally:
        for name, old in saved.items():
            if old is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = old


def load_launch_description(path: Path = LAUNCH_FILE) -> LaunchDescription:
    """``generate_launch_description()`` of a launch file (the demo's), built from the stand-ins."""
    with _standin_modules():
        namespace = runpy.run_path(str(path))
        description: LaunchDescription = namespace["generate_launch_description"]()
    return description


def resolve(value: Any, arguments: dict[str, str], share: Path) -> str:
    """What launch makes of a substitution (or a list of them) at launch time."""
    if isinstance(value, str):
        return value
    if isinstance(value, list):
        return "".join(resolve(v, arguments, share) for v in value)
    if isinstance(value, LaunchConfiguration):
        return arguments[value.args[0]]
    if isinstance(value, FindPackageShare):
        return str(share / value.args[0])
    if isinstance(value, ParameterValue):
        return resolve(value.args[0], arguments, share)
    raise TypeError(f"unexpected substitution {value!r}")


def launch_arguments(description: LaunchDescription, share: Path, **given: str) -> dict[str, str]:
    """The launch arguments as ``ros2 launch ... name:=value`` sets them, defaults resolved."""
    values: dict[str, str] = {}
    for arg in (e for e in description.args[0] if isinstance(e, DeclareLaunchArgument)):
        name = arg.args[0]  # in order: a default may use an earlier argument
        if name not in given and "default_value" not in arg.kwargs:
            raise KeyError(f"launch argument {name!r} is required (it has no default)")
        values[name] = given[name] if name in given else resolve(arg.kwargs["default_value"], values, share)
    return values


def launch_nodes(description: LaunchDescription) -> dict[str, Node]:
    """The launched nodes by executable."""
    return {e.kwargs["executable"]: e for e in description.args[0] if isinstance(e, Node)}


def share_with_presets(tmp: Path) -> Path:
    """An install ``share`` directory with ``ppc_sim_pkg/config`` = the repository's presets."""
    share = tmp / "share"
    (share / "ppc_sim_pkg").mkdir(parents=True, exist_ok=True)
    link = share / "ppc_sim_pkg" / "config"
    if not link.exists():
        link.symlink_to(REPO / "config", target_is_directory=True)
    return share


@dataclass
class LaunchedProcess:
    """One process of the launch file: its console script, node name, arguments, parameters."""

    executable: str
    name: str
    arguments: list[str]
    params_file: str | None
    params: dict[str, Any] = field(default_factory=dict)
    remappings: dict[str, str] = field(default_factory=dict)


def launched_processes(share: Path, *, path: Path = LAUNCH_FILE,
                       **given: str) -> list[LaunchedProcess]:
    """The processes of a launch file in its order, with ``name:=value`` launch arguments."""
    description = load_launch_description(path)
    args = launch_arguments(description, share, **given)
    out = []
    for exe, node in launch_nodes(description).items():
        params_file: str | None = None
        params: dict[str, Any] = {}
        for entry in node.kwargs.get("parameters", []):
            if isinstance(entry, dict):
                params.update({k: resolve(v, args, share) if not isinstance(v, (int, float, bool)) else v
                               for k, v in entry.items()})
            else:
                assert params_file is None, "one params file per node here"
                params_file = resolve(entry, args, share)
        remaps = {resolve(a, args, share): resolve(b, args, share)
                  for a, b in node.kwargs.get("remappings", [])}
        out.append(LaunchedProcess(exe, node.kwargs["name"],
                                   [resolve(a, args, share) for a in node.kwargs.get("arguments", [])],
                                   params_file, params, remaps))
    return out


def start_in_group(env: RosEnv, executable: str, *, group: int, name: str | None = None,
                   params_file: str | Path | None = None, params: dict[str, Any] | None = None,
                   arguments: list[str] | None = None, node_name: str | None = None,
                   remappings: dict[str, str] | None = None) -> NodeProcess:
    """Start a console script in process group ``group`` (0: a new one, led by it).

    ``arguments`` are the program's own (given after ``--ros-args ... --``, where rclpy's
    argument parser hands them back); ``node_name`` and ``remappings`` are remapped as launch
    does.
    """
    from ros_processes import VENV_BIN

    extra = ["-r", f"__node:={node_name}"] if node_name else []
    for source, target in (remappings or {}).items():
        extra += ["-r", f"{source}:={target}"]
    if arguments:
        extra += ["--", *arguments]
    return env.start(str(EXEC_IN_GROUP), name=name or executable, params_file=params_file,
                     params=params, extra_args=extra,
                     env={"PPC_EXEC": str(VENV_BIN / executable), "PPC_PGID": str(group)})


def start_launched(env: RosEnv, processes: list[LaunchedProcess]) -> tuple[int, list[NodeProcess]]:
    """Start the processes of a launch description in one new process group; (group, processes)."""
    started: list[NodeProcess] = []
    group = 0
    for p in processes:
        proc = start_in_group(env, p.executable, group=group, params_file=p.params_file,
                              params=p.params, arguments=p.arguments, node_name=p.name,
                              remappings=p.remappings)
        if not group:
            group = proc.pid
            _wait_for_group(proc.pid)
        started.append(proc)
    return group, started


def _wait_for_group(pid: int, timeout: float = 10.0) -> None:
    """Wait until ``pid`` leads its own process group (the wrapper's setpgid ran)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if os.getpgid(pid) == pid:
                return
        except ProcessLookupError:
            raise AssertionError(f"process {pid} exited before it led its process group") from None
        time.sleep(0.01)
    raise AssertionError(f"process {pid} did not lead its process group within {timeout} s")


@dataclass
class StopReport:
    """How a stop went: exit codes by executable and the signals needed beyond SIGINT."""

    exit_codes: dict[str, int | None]
    sigterm: list[str]
    sigkill: list[str]
    seconds: float


def _wait_all(procs: list[NodeProcess], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(p.alive() for p in procs):
        time.sleep(0.02)


def ctrl_c_under_launch(group: int, procs: list[NodeProcess], *,
                        launch_sigint_delay_s: float = 0.01) -> StopReport:
    """Ctrl-C in the terminal of ``ros2 launch``: what each child gets, in order.

    The terminal's SIGINT to the whole group; launch's own SIGINT to each child a moment
    later; SIGTERM to those still running after 5 s; SIGKILL 5 s after that.
    """
    t0 = time.monotonic()
    os.killpg(group, signal.SIGINT)
    time.sleep(launch_sigint_delay_s)
    for p in procs:
        p.interrupt()
    _wait_all(procs, LAUNCH_SIGTERM_TIMEOUT_S)
    sigterm = [_label(p) for p in procs if p.alive()]
    for p in procs:
        if p.alive():
            p.proc.send_signal(signal.SIGTERM)
    _wait_all(procs, LAUNCH_SIGKILL_TIMEOUT_S)
    sigkill = [_label(p) for p in procs if p.alive()]
    for p in procs:
        if p.alive():
            p.kill()
    seconds = time.monotonic() - t0
    return StopReport({_label(p): p.proc.returncode for p in procs}, sigterm, sigkill, seconds)


def _label(proc: NodeProcess) -> str:
    return proc.log_path.stem.rsplit("-", 1)[0]
