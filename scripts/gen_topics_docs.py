"""Write ppc_msgs_notes/topics.md from the interface module (the one place it is declared).

The topics, their endpoints and QoS, the array layouts and the services are
``ppc_controller_pkg/core/wire/interface.py``; the structure of the funnel diagnostics is
``ppc_controller_pkg/core/wire/diagnostics_layout.py``. The prose around the tables is this
script's template.

Run ``.venv/bin/python scripts/gen_topics_docs.py``; tests/test_generated_pages.py fails when the
committed file differs from what this script writes.
"""

from __future__ import annotations

import sys

import generated_page  # scripts/, beside this file
from ppc_controller_pkg.core.supervision.node_config import ControllerNodeConfig
from ppc_controller_pkg.core.wire import diagnostics_layout as dl
from ppc_controller_pkg.core.wire import feedback
from ppc_controller_pkg.core.wire import interface as wire
from ppc_sim_pkg.core.sim_config import SimConfig

OUT = generated_page.NOTES / "topics.md"
COMMAND = ".venv/bin/python scripts/gen_topics_docs.py"


def _escape(text: str) -> str:
    return text.replace("|", "\\|")


def _endpoints(endpoints: tuple[wire.Endpoint, ...]) -> str:
    return ", ".join(f"`{e.node}`" if e.node != wire.USER else "user" for e in endpoints)


def _topic_table() -> list[str]:
    rows = ["| topic | type | publisher → subscriber | frame | rate | content |",
            "|---|---|---|---|---|---|"]
    for t in wire.TOPICS:
        content = t.content
        if t.layout is not None:
            content += f"; layout `{t.layout.label}` below"
        rows.append(f"| `{t.absolute}` | `{t.msgtype}` | {_endpoints(t.publishers)} → "
                    f"{_endpoints(t.subscribers)} | {_escape(t.frame)} | {_escape(t.rate)} | "
                    f"{_escape(content)} |")
    return rows


def _qos_table() -> list[str]:
    rows = ["| topic | node | end | QoS | why |", "|---|---|---|---|---|"]
    for t in wire.TOPICS:
        for role, endpoints in (("pub", t.publishers), ("sub", t.subscribers)):
            for e in endpoints:
                node = f"`{e.node}`" if e.node != wire.USER else "user"
                qos = e.qos.text() if e.qos is not None else "the user's"
                rows.append(f"| `{t.absolute}` | {node} | {role} | {qos} | {_escape(e.note)} |")
    return rows


def _indices(s: slice) -> str:
    return str(s.start) if s.stop - s.start == 1 else f"{s.start}-{s.stop - 1}"


def _funnel_table() -> list[str]:
    position, pose = dl.field_slices(3), dl.field_slices(6)
    rows = ["| index (m = 3) | index (m = 6) | field | unit | meaning |", "|---|---|---|---|---|"]
    for f in wire.FUNNEL_LAYOUT.fields:
        rows.append(f"| {_indices(position[f.name])} | {_indices(pose[f.name])} | `{f.name}` | "
                    f"{f.unit} | {_escape(f.meaning)} |")
    return rows


def _status_table() -> list[str]:
    rows = ["| index | field | unit | meaning |", "|---|---|---|---|"]
    for i, f in enumerate(wire.SIM_STATUS.fields):
        rows.append(f"| {i} | `{f.name}` | {f.unit} | {_escape(f.meaning)} |")
    return rows


def _level_table() -> list[str]:
    rows = ["| status | level | when |", "|---|---|---|"]
    for name, rules in ((feedback.CONTROLLER_STATUS_NAME, feedback.CONTROLLER_RULES),
                        (feedback.SIM_STATUS_NAME, feedback.SIM_RULES)):
        for rule in rules:
            rows.append(f"| `{name}` | {feedback.LEVEL_NAMES[rule.level]} | {_escape(rule.says)} |")
    return rows


def _outcome_table() -> list[str]:
    rows = ["| outcome | level |", "|---|---|"]
    rows += [f"| `{outcome}` | {feedback.LEVEL_NAMES[level]} |"
             for outcome, level in feedback.OUTCOME_LEVELS.items()]
    return rows


def _service_table() -> list[str]:
    rows = ["| service | type | node | effect |", "|---|---|---|---|"]
    groups = {"rcl_interfaces/srv/": wire.PARAMETER_SERVICE_TYPES,
              "lifecycle_msgs/srv/": wire.LIFECYCLE_SERVICE_TYPES}
    grouped = {name for names in groups.values() for name in names}
    for s in wire.SERVICES:  # the node's own services, one row each
        if s.name not in grouped:
            rows.append(f"| `{s.absolute}` | `{s.srvtype}` | `{s.node}` | {_escape(s.effect)} |")
    for prefix, names in groups.items():  # the standard ones, one row per node
        for node in (wire.SIM_NODE, wire.CONTROLLER_NODE):
            services = [s for s in wire.SERVICES if s.node == node and s.name in names]
            if not services:
                continue
            listed = ", ".join(f"`{s.absolute.rsplit('/', 1)[1]}`" for s in services)
            types = ", ".join(sorted({s.srvtype.rsplit("/", 1)[1] for s in services}))
            effect = _escape(services[0].effect).replace("parameters.md",
                                                         "[parameters.md](parameters.md)")
            rows.append(f"| `/{node}/`: {listed} | `{prefix}`: {types} | `{node}` | {effect} |")
    return rows


def _ms(seconds: object) -> str:
    return f"{float(str(seconds)) * 1e3:g} ms"


def render() -> str:
    """The Markdown of ppc_msgs_notes/topics.md."""
    batch = ControllerNodeConfig.spec("diagnostics_batch")
    priority = SimConfig.spec("realtime_priority")
    command_timeout = _ms(SimConfig.spec("command_timeout").default)
    state_timeout = _ms(ControllerNodeConfig.spec("state_timeout").default)
    check_delay = ControllerNodeConfig.spec("check_delay").default
    waiting = SimConfig.spec("wait_for_subscribers").default
    n3, n6 = dl.size(3), dl.size(6)
    v2, v1 = "ppc_funnel_v2", "ppc_funnel_v1"
    lines = [
        "# Topics and services",
        "",
        "Generated by `scripts/gen_topics_docs.py` from `ppc_controller_pkg/core/wire/interface.py`",
        "(and the field structure of `core/wire/diagnostics_layout.py`), where the interface is",
        "declared once; the nodes, the recorder, the bag writer, the scripts and the tests import",
        "it. Do not edit by hand.",
        "",
        "Standard Jazzy types only. Names are relative in the nodes (shown here resolved in the root",
        "namespace) and remap the ROS way (`--ros-args -r joint_states:=/arm/joint_states`).",
        "",
        "- Joint arrays. Any arm, by its URDF: the paper's 3-DOF arm by default (`joint_1, joint_2,",
        "  joint_3`, see [robot.md](robot.md)), the Franka Panda and the UR5 in the shipped pose",
        "  presets. The sim publishes `joint_states` with the simulated model's joints in the URDF's",
        "  order (its `joint_names` selects them; empty: every movable joint). The controller",
        "  matches a joint state's joints by name (reordered to its model; joints it does not",
        "  control are ignored) and sends its commands in the order of its own `joint_names`; a",
        "  preset gives both nodes the same joints in the same order.",
        "- Task-space arrays: the position task `x, y, z` [m], the pose task `x, y, z, rx, ry, rz`",
        "  [m, rad] (rx, ry, rz: the rotation vector to the goal orientation), in the controller's",
        "  `base_frame` (`base_link` for the paper's arm, the preset's otherwise). Both tasks run",
        "  live (`task_space` of the controller) and offline.",
        "- The times in the data (joint-state stamps, the funnel's t and t_goal, `/clock`) are",
        "  simulated time from the sim's clock (integer nanoseconds in `builtin_interfaces/Time`);",
        "  a lockstep run and `ppc-simulate` see bit-identical stamps. `/diagnostics` and",
        "  `/ppc/markers` are stamped with the publishing node's clock: the wall clock, unless the",
        "  node runs with `use_sim_time` (RViz and rqt read them on their own clock).",
        "",
        *_topic_table(),
        "",
        "## QoS of each endpoint",
        "",
        "Keep-last history everywhere; deadline, lifespan and liveliness are the defaults. A reliable",
        "reader does not match a best-effort writer, and a transient-local reader does not match a",
        "volatile writer. Nodes named here are ours (`ppc_demo` is `scripts/demo.py`'s); *user* is",
        "any other node, whose QoS is its own choice within what matches.",
        "",
        *_qos_table(),
        "",
        f"## `{wire.TORQUE_COMMAND.absolute}`: layout `{wire.TORQUE_LAYOUT.label}`",
        "",
        f"`data` = {wire.TORQUE_LAYOUT.entries}. In realtime mode the sim's subscription belongs",
        f"to its hidden helper node `{wire.SIM_COMMANDS_NODE}` (`ros2 node list -a` shows it), whose",
        "tick thread takes the commands at each deadline with the time DDS received them; in",
        f"lockstep `{wire.SIM_NODE}` subscribes itself.",
        "",
        f"## `{wire.FUNNEL.absolute}`: layout `{wire.FUNNEL_LAYOUT.label}`",
        "",
        f"A message holds k samples of N values, row-major: `layout.dim[0]` = {{label `{dl.BATCH_LABEL}`,",
        f"size k, stride k N}}, `layout.dim[1]` = {{label `{dl.LAYOUT_LABEL}`, size N, stride N}},",
        "`data` = k N values (sample i at `data[i N : (i + 1) N]`). k is at most the controller's",
        f"`diagnostics_batch` ({batch.minimum}-{batch.maximum}, default {batch.default}, live): "
        "one message per state cost the 1 kHz loop a",
        "publication per period and woke every subscriber (the recorder) a thousand times a second.",
        "No sample is dropped or reordered, and none is held back when it matters: the first",
        "sample, a new funnel (`t_goal`), a change of `mode` and a new violation (`violation_count`)",
        "go out at once with the samples before them; no sample waits more than about 20 ms (the",
        "node's 100 Hz tick sends what waited 10 ms); the node sends what waits when it stops. With",
        "`diagnostics_batch: 1` every message holds one sample (for a plotting tool that reads",
        "`data[i]` of each message). Bags written by `ppc-simulate` (and recordings of earlier",
        "versions) hold one sample a message with one dimension, `layout.dim[0]` = {label",
        f"`{dl.LAYOUT_LABEL}`, size N, stride N}}; `ppc-analyze` reads both",
        "(`diagnostics_layout.message_rows`).",
        "",
        f"For a task of m components, N = {dl.size(0)} + {dl.size(1) - dl.size(0)} m: "
        f"**{n3} for the position task** (m = 3: x, y, z)",
        f"and **{n6} for the pose task** (m = 6: x, y, z, then rx, ry, rz, the rotation vector to the",
        "goal orientation). The task dimension is the field `task_dim` (index "
        f"{dl.field_slices(3)['task_dim'].start}; a reader checks",
        "it against N). Position components are in metres, orientation components in radians. Each",
        "component has its own funnel width `rho` (per-component funnels, `rho_0_per_axis`; with",
        "one funnel for every component the m entries are equal). `data` holds, in order:",
        "",
        *_funnel_table(),
        "",
        "`ppc_controller_pkg.core.wire.diagnostics_layout` encodes and decodes it (the analysis uses",
        "the same module: `decode` for one array, `columns` for a bag's rows). Before the first goal",
        "the controller holds the position it first saw: `goal` is that position and, with M = 0,",
        "each axis has the symmetric funnel (M = 1 there).",
        "",
        "Older bags are decoded too, by their label (or, without one, by their length):",
        "",
        f"| label | N | difference to {dl.LAYOUT_LABEL.rsplit('_', 1)[1]} |",
        "|---|---|---|",
        f"| `{v2}` | {dl.size(0, v2)} + {dl.size(1, v2) - dl.size(0, v2)} m ({dl.size(3, v2)} for m = 3) "
        "| one scalar `rho` at index 2 (no `task_dim`; m from N), then `error` ... `mode` as in v3 |",
        f"| `{v1}` | {dl.size(0, v1)} + {dl.size(1, v1) - dl.size(0, v1)} m ({dl.size(3, v1)} for m = 3) "
        "| v2 without `mode` (decoded as 0, the law) |",
        "",
        "A v2/v1 `rho` is decoded as that value on every component.",
        "",
        f"## `{wire.SIM_STATUS_TOPIC.absolute}`: layout `{wire.SIM_STATUS.label}`",
        "",
        f"One sample a message: `layout.dim[0]` = {{label `{wire.SIM_STATUS.label}`, size "
        f"{len(wire.SIM_STATUS.fields)}, stride {len(wire.SIM_STATUS.fields)}}}.",
        "",
        *_status_table(),
        "",
        "`Float64MultiArray` carries no stamp, so the sim cannot tell which state a command answers:",
        "it takes the first command after a publication as that state's answer (the controller",
        "answers each state once, in order). A command later than a period shows as a miss of its",
        "period, then as a short latency in the next one; runs of misses show how late it was.",
        "",
        "## Feedback: `/ppc/goal_status`, `/diagnostics`, `/ppc/markers`",
        "",
        "Built by `ppc_controller_pkg/core/wire/feedback.py` (its docstring has the details).",
        f"Each goal the controller receives gets one `{wire.GOAL_STATUS.absolute}` status, "
        "with the level of its outcome:",
        "",
        *_outcome_table(),
        "",
        f"On `{wire.DIAGNOSTICS.absolute}` each node's status has the highest level of the rules "
        "that apply (OK",
        "when none does); its message is the node's state followed by what each of them says.",
        "A rule about a counter applies to the report in which the counter grew (the counts are",
        "among the values):",
        "",
        *_level_table(),
        "",
        "## Services",
        "",
        *_service_table(),
        "",
        "## Timing contract",
        "",
        "- `realtime` (default): a wall-clock tick at `rate_hz`. At each tick the sim integrates the",
        "  period that just ended, then publishes the new state. `actuation: on_arrival` (default):",
        "  each valid command applies from the moment it arrives, as a drive does; the part of a",
        "  period before the first arrival runs on the command in effect. The loop therefore runs",
        "  with its real latency, one round trip (0.3-0.6 ms here at 1 kHz); the shipped `_1khz`",
        "  presets hold their funnel with one period of delay (`ppc-check --delay 1`).",
        "  `actuation: start_of_period` applies the first answer to a state over that state's whole",
        "  period (zero latency, the lockstep model), for comparison. A period without a command is",
        f"  a deadline miss, counted in `{wire.SIM_STATUS_TOPIC.absolute}`. With no valid command for",
        f"  `command_timeout` ({command_timeout}) after a state it published "
        "the sim applies zero torque, says",
        "  so once in its log, and resumes when commands return (a sim the host froze published",
        "  nothing to answer meanwhile, and does not engage it on waking). The clock starts at the",
        "  first valid command.",
        "- Scheduling: both nodes run on the default scheduler (what an ordinary Linux machine gives",
        f"  a user). `realtime_priority` (1-{priority.maximum}, both nodes, read-only) "
        "asks SCHED_FIFO for the one",
        "  thread that runs the loop (the sim's tick, the controller's executor thread), never for",
        "  the DDS threads; it is meant for a PREEMPT_RT machine with rtprio permission.",
        "- `lockstep`: each step waits for the command answering the last published state, then steps",
        "  at once (deterministic; `rate_hz` is the simulated rate only).",
        f"- `wait_for_subscribers` (sim, default {waiting}): the first state is published only once",
        f"  `{wire.JOINT_STATES.absolute}` has that many matched subscriptions (2 = the controller "
        "and a recorder),",
        "  so that a recording holds the run from t = 0. Until then nothing is published.",
        "- The controller answers every state once, from that state (t = its stamp); when no state",
        f"  arrived for `state_timeout` ({state_timeout}) it sends its final command once (g(q) at the",
        "  last state, or zero: `inactive_command`) with one log line, and it sends it again before it",
        "  exits. When the law does not command it answers every state with `inactive_command`.",
        "- The controller's sampled-data check runs in a child process and assumes a command delay",
        f"  of `check_delay` periods (default {check_delay:g}) or the controller's "
        "measured answer time (p99 over",
        "  the last second), whichever is larger, and runs again when that answer time moves by",
        "  more than a quarter period, up or down (at most every 5 s). A parameter change takes",
        "  effect between two states; one `set_parameters` request (`ros2 param load`) is",
        "  validated and taken as one set, by the controller and by the sim.",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(generated_page.write(OUT, render))
