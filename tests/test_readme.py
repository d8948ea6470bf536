"""The README is a front door that stays true: short, and every name in it exists.

Checked against the sources, never against a copy: at most ``MAX_README_LINES`` lines; every
repository path and link it names exists (link anchors included); every ``make`` target and
variable is the Makefile's and every ``CASE=`` a case of ``scripts/demo.py``; every console
script is an entry point of the package it is run from (``setup.py``), with the options its
parser declares; the ``ros2 launch`` arguments are the launch file's, ``mode:=`` its default;
every topic, service, node, parameter (and ``name: value`` pair) is the interface's and the
specs'; every preset is named. The notes' index lists every note, the core-API block of
``theory.md`` runs, and the measurement log carries dates and no worktree hashes.
Each extractor is tried on a wrong text first, so a check that matches nothing fails.
"""

from __future__ import annotations

import argparse
import ast
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from ppc_controller_pkg.core.law.controller_config import PARAMETER_SPECS as LAW_SPECS
from ppc_controller_pkg.core.schema.parameter_spec import ParameterSpec
from ppc_controller_pkg.core.supervision.node_config import NODE_PARAMETER_SPECS
from ppc_controller_pkg.core.wire import interface
from ppc_sim_pkg.core.sim_config import PARAMETER_SPECS as SIM_SPECS

from ppc_sim_pkg import analyze, check, simulate

pytestmark = pytest.mark.core

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
NOTES = REPO / "ppc_msgs_notes"
MAX_README_LINES = 150
#: The top-level entries a repository path in the README starts with.
TOP = ("ppc_controller_pkg/", "ppc_sim_pkg/", "ppc_msgs_notes/", "config/", "scripts/", "tests/",
       ".ci/", "Makefile", "requirements.lock", "mypy.ini")
#: The tools' parsers, where the module imports no ROS (the options they really take).
TOOL_PARSERS: dict[str, Callable[[], argparse.ArgumentParser]] = {
    "ppc-simulate": simulate._parser,  # noqa: SLF001 - the parser main() uses
    "ppc-check": check._parser,  # noqa: SLF001
    "ppc-analyze": analyze.build_parser,
}
#: The others (the recorder imports rclpy, the demo is a script): their ``add_argument`` calls.
TOOL_SOURCES = {
    "recorder": "ppc_sim_pkg/ppc_sim_pkg/recorder.py",
    "ppc-record": "ppc_sim_pkg/ppc_sim_pkg/recorder.py",
    "scripts/demo.py": "scripts/demo.py",
}
SPEC_SETS: dict[str, dict[str, ParameterSpec]] = {
    interface.CONTROLLER_NODE: {**LAW_SPECS, **NODE_PARAMETER_SPECS},
    interface.SIM_NODE: dict(SIM_SPECS),
}
ALL_SPECS: dict[str, ParameterSpec] = {**SPEC_SETS[interface.SIM_NODE],
                                       **SPEC_SETS[interface.CONTROLLER_NODE]}


# -- what the text names ---------------------------------------------------------------------
def code_spans(text: str) -> list[str]:
    """Inline code (`...`) and the lines of indented code blocks."""
    spans = re.findall(r"`([^`\n]+)`", text)
    spans += [line.strip() for line in text.splitlines() if line.startswith("    ")]
    return spans


def commands(text: str, *, comments: bool = False) -> list[str]:
    """Every command line of the indented code blocks, continuation lines joined (comments cut)."""
    out: list[str] = []
    pending = ""
    for line in text.splitlines():
        if not line.startswith("    ") and not pending:
            continue
        line = line.strip()
        pending = f"{pending} {line}" if pending else line
        if pending.endswith("\\"):
            pending = pending[:-1].rstrip()
            continue
        if pending.count('"') % 2 == 0:
            out.append(pending if comments else re.sub(r"\s+#\s.*$", "", pending))
            pending = ""
    return out


def repo_paths(text: str) -> set[str]:
    """Repository paths named in code spans and in link targets (anchors cut)."""
    found: set[str] = set()
    pattern = r"(?<![\w/$.~-])((?:" + "|".join(re.escape(t) for t in TOP) + r")[\w./*-]*)"
    for span in code_spans(text):
        found.update(m.rstrip(".,:;)") for m in re.findall(pattern, span))
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if not re.match(r"\w+://", target):
            found.add(target)
    # $P: the installed presets, share/ppc_sim_pkg/config (the repository's config/)
    found.update("config/" + name for name in re.findall(r"\$P/([\w.-]+)", text))
    return found


def missing_paths(text: str, base: Path) -> list[str]:
    """The named paths (relative to ``base`` for links, to the repository otherwise) that do not exist."""
    gone = []
    for path in sorted(repo_paths(text)):
        candidates = [REPO / path, base / path]
        if not any(sorted(c.parent.glob(c.name)) if "*" in path else c.exists() for c in candidates):
            gone.append(path)
    return gone


def slug(heading: str) -> str:
    """A heading's anchor as GitHub makes it."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def missing_anchors(text: str, base: Path) -> list[str]:
    """Links ``file.md#anchor`` whose file has no such heading."""
    gone = []
    for target, anchor in re.findall(r"\]\(([^)#\s]+\.md)#([^)\s]+)\)", text):
        doc = (base / target).read_text()
        anchors = {slug(h) for h in re.findall(r"^#+\s+(.*)$", doc, re.MULTILINE)}
        if anchor not in anchors:
            gone.append(f"{target}#{anchor}")
    return gone


def console_scripts() -> dict[str, set[str]]:
    """Each package's console scripts, from its setup.py."""
    out = {}
    for pkg in ("ppc_controller_pkg", "ppc_sim_pkg"):
        setup = (REPO / pkg / "setup.py").read_text()
        out[pkg] = set(re.findall(r'"([\w.-]+) = [\w.]+:\w+"', setup))
    return out


def declared_options(tool: str) -> set[str]:
    """The option strings ``tool`` takes: its parser's, or its source's ``add_argument`` calls."""
    if tool in TOOL_PARSERS:
        return set(TOOL_PARSERS[tool]()._option_string_actions)  # noqa: SLF001 - argparse's table
    options: set[str] = set()
    for node in ast.walk(ast.parse((REPO / TOOL_SOURCES[tool]).read_text())):
        if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "add_argument":
            options.update(a.value for a in node.args
                           if isinstance(a, ast.Constant) and isinstance(a.value, str))
    return options


def tool_problems(text: str) -> list[str]:
    """Console scripts that are not entry points of their package, and options no parser declares."""
    scripts = console_scripts()
    every = set().union(*scripts.values())
    problems = []
    for cmd in commands(text, comments=True) + code_spans(text):
        words = cmd.split()
        for i, word in enumerate(words):
            tool = None
            if word == "run" and i >= 1 and words[i - 1] == "ros2" and i + 2 < len(words) \
                    and not words[i + 1].startswith("-"):
                pkg, tool = words[i + 1], words[i + 2]
                if tool not in scripts.get(pkg, set()) and tool != "TOOL":
                    problems.append(f"ros2 run {pkg} {tool}: not a console script of {pkg}")
                    continue
            elif word.startswith(".venv/bin/"):
                tool = word.removeprefix(".venv/bin/")
                if tool not in every and tool != "TOOL":
                    problems.append(f"{word}: no such console script")
                    continue
            elif word == "scripts/demo.py":
                tool = word
            if tool is None or (tool not in TOOL_SOURCES and tool not in TOOL_PARSERS):
                continue
            declared = declared_options(tool)
            for option in words[i + 1:]:
                option = option.strip("[]")
                if option.startswith("-") and option not in declared:
                    problems.append(f"{tool} {option}: not an option it declares")
    for name in re.findall(r"`(ppc-[a-z]+)", text):
        if name not in every:
            problems.append(f"{name}: no such console script")
    return list(dict.fromkeys(problems))


def make_problems(text: str) -> list[str]:
    """``make`` targets and variables the Makefile lacks, and ``CASE=`` values demo.py lacks."""
    makefile = (REPO / "Makefile").read_text()
    targets = set(re.findall(r"^([\w-]+):", makefile, re.MULTILINE))
    variables = set(re.findall(r"^([A-Z_]+) \?=", makefile, re.MULTILINE))
    demo = (REPO / "scripts" / "demo.py").read_text()
    cases = set(re.findall(r'"(\w+)": REPO / "config"', demo))
    problems = []
    for words in (s.split() for s in code_spans(text)):
        for i, word in enumerate(words):
            if word == "make" and i + 1 < len(words) and "=" not in words[i + 1]:
                if words[i + 1] not in targets:
                    problems.append(f"make {words[i + 1]}: no such target")
    assignments = [w for span in code_spans(text) if span.startswith("make ") or
                   re.fullmatch(r"[A-Z_]+=\S+", span) for w in span.split()]
    for name, value in (w.split("=", 1) for w in assignments if re.match(r"[A-Z_]+=", w)):
        value = value.strip("'")
        if name not in variables:
            problems.append(f"{name}=: not a variable of the Makefile")
        elif name == "CASE" and value not in cases:
            problems.append(f"CASE={value}: not a case of scripts/demo.py {sorted(cases)}")
    return problems


def launch_problems(text: str) -> list[str]:
    """``ros2 launch`` lines: the file, its arguments, and ``mode:=`` against its default."""
    problems = []
    for cmd in commands(text):
        m = re.match(r"ros2 launch (\S+) (\S+)(.*)", cmd)
        if not m:
            continue
        path = REPO / m.group(1) / "launch" / m.group(2)
        if not path.is_file():
            problems.append(f"{path}: no such launch file")
            continue
        defaults: dict[str, str | None] = {}
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "DeclareLaunchArgument":
                name = node.args[0]
                default = next((k.value for k in node.keywords if k.arg == "default_value"), None)
                if isinstance(name, ast.Constant) and isinstance(name.value, str):
                    value = default.value if isinstance(default, ast.Constant) else None
                    defaults[name.value] = value if isinstance(value, str) else None
        given = dict(re.findall(r"(\w+):=(\S+)", m.group(3)))
        for arg in given:
            if arg not in defaults:
                problems.append(f"{arg}:= is not an argument of {m.group(2)} {sorted(defaults)}")
        if given.get("preset") and not (REPO / "config" / f"{given['preset']}.yaml").is_file():
            problems.append(f"preset:={given['preset']}: no such preset")
        if "mode" not in given or given["mode"] != defaults.get("mode"):
            problems.append(f"the launch line says mode:={given.get('mode')}, "
                            f"the launch file's default is {defaults.get('mode')}")
    return problems


def interface_problems(text: str) -> list[str]:
    """Topics, services, nodes and parameters of the ``ros2`` commands the interface lacks."""
    topics = {t.absolute for t in interface.TOPICS}
    services = {s.absolute for s in interface.SERVICES}
    problems = []
    for cmd in commands(text) + code_spans(text):
        if m := re.search(r"ros2 topic (?:pub|echo)(?: --once| -w \d| --full-length)* (\S+)", cmd):
            if m.group(1) not in topics:
                problems.append(f"{m.group(1)}: not a topic of the interface")
        if m := re.search(r"ros2 service call (\S+)", cmd):
            if m.group(1) not in services:
                problems.append(f"{m.group(1)}: not a service of the interface")
        if m := re.search(r"ros2 (?:param (set|load|get)|lifecycle set) /(\w+) ?(\S*)", cmd):
            node, name = m.group(2), m.group(3)
            if node not in SPEC_SETS:
                problems.append(f"/{node}: not a node of the product")
            elif m.group(1) == "set" and name not in SPEC_SETS[node]:
                problems.append(f"{name}: not a parameter of /{node}")
    return list(dict.fromkeys(problems))


def parameter_problems(text: str, allowed: set[str]) -> list[str]:
    """snake_case names in code that are neither parameters nor ``allowed``; wrong ``name: value``."""
    problems = []
    for span in code_spans(text):
        if re.fullmatch(r"[a-z][a-z0-9]*(?:_[a-z0-9]+)+", span):
            if span not in ALL_SPECS and span not in allowed:
                problems.append(f"`{span}`: not a parameter, a preset or a frame")
        pairs = re.findall(r"-p (\w+):=(\S+)", span)
        if m := re.fullmatch(r"([a-z_]+): (\S+)", span):
            pairs.append((m.group(1), m.group(2)))
        for name, value in pairs:
            spec = ALL_SPECS.get(name)
            if spec is None:
                problems.append(f"`{span}`: {name} is not a parameter")
                continue
            try:
                spec.parse(yaml.safe_load(value))
            except Exception as exc:  # the spec says why
                problems.append(f"`{span}`: {exc}")
    return list(dict.fromkeys(problems))


def presets() -> set[str]:
    """The stems of the shipped presets."""
    return {p.stem for p in (REPO / "config").glob("*.yaml")}


def frames() -> set[str]:
    """The base frames the presets name."""
    out = {"base_link"}
    for path in (REPO / "config").glob("*.yaml"):
        doc: dict[str, Any] = yaml.safe_load(path.read_text())
        frame = doc.get("ppc_controller", {}).get("ros__parameters", {}).get("base_frame")
        if frame:
            out.add(frame)
    return out


# -- the checks fail on a wrong text ----------------------------------------------------------
WRONG = """
    make demoo CASE=panda_arm
    ros2 run ppc_sim_pkg controller_node --ros-args --params-file $P/paper_t1.yaml
    .venv/bin/ppc-simulate --params config/paper_t1.yaml --rate-hz 1000
    ros2 launch ppc_sim_pkg ppc_demo.launch.py presett:=x mode:=lockstep
    ros2 topic echo /ppc/funel
    ros2 service call /ppc_controller/recovr std_srvs/srv/Trigger
    ros2 param set /ppc_controller k_epsilon 0.5

See `ppc_controller_pkg/ppc_controller_pkg/dds_transport.py`, [x](ppc_msgs_notes/nope.md),
[y](ppc_msgs_notes/measurements.md#no-such-heading), `ppc-chek`, `on_violation: hold`,
`rho_infinity`, `-p autostart:=maybe`, `--params-file $P/paper_t3.yaml`.

    ros2 run ppc_sim_pkg ppc-analyze bag   # [--plot DIR]
"""


def test_each_check_catches_a_wrong_text() -> None:
    assert missing_paths(WRONG, REPO) == [
        "config/paper_t3.yaml", "ppc_controller_pkg/ppc_controller_pkg/dds_transport.py",
        "ppc_msgs_notes/nope.md"]
    assert missing_anchors(WRONG, REPO) == ["ppc_msgs_notes/measurements.md#no-such-heading"]
    tools = tool_problems(WRONG)
    assert any("controller_node: not a console script of ppc_sim_pkg" in p for p in tools), tools
    assert any("--rate-hz" in p for p in tools) and any("ppc-chek" in p for p in tools), tools
    assert any("ppc-analyze --plot:" in p for p in tools), tools
    assert make_problems(WRONG) == ["make demoo: no such target",
                                    "CASE=panda_arm: not a case of scripts/demo.py "
                                    "['panda', 't1', 't2', 'ur5']"]
    launch = launch_problems(WRONG)
    assert any("presett:=" in p for p in launch) and any("mode:=lockstep" in p for p in launch)
    assert interface_problems(WRONG) == ["/ppc/funel: not a topic of the interface",
                                         "/ppc_controller/recovr: not a service of the interface",
                                         "k_epsilon: not a parameter of /ppc_controller"]
    params = parameter_problems(WRONG, presets() | frames())
    assert any("on_violation='hold' must be one of" in p for p in params), params
    assert any("`rho_infinity`" in p for p in params), params
    assert any("autostart='maybe' must be true or false" in p for p in params), params


# -- the README -------------------------------------------------------------------------------
def test_the_readme_is_at_most_150_lines() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines"


def test_every_path_and_link_of_the_readme_exists() -> None:
    text = README.read_text()
    assert len(repo_paths(text)) > 20, "the extractor found almost nothing"
    assert missing_paths(text, REPO) == []
    assert missing_anchors(text, REPO) == []


def test_every_tool_target_and_launch_argument_of_the_readme_exists() -> None:
    text = README.read_text()
    assert tool_problems(text) == []
    assert make_problems(text) == []
    assert launch_problems(text) == []
    assert "ros2 launch" in text and "ros2 run ppc_sim_pkg ppc-simulate" in text


def test_every_topic_service_and_parameter_of_the_readme_exists() -> None:
    text = README.read_text()
    assert interface_problems(text) == []
    assert parameter_problems(text, presets() | frames()) == []


def test_the_readme_names_every_preset() -> None:
    text = README.read_text()
    assert sorted(p for p in presets() if f"`{p}`" not in text) == []


# -- the notes --------------------------------------------------------------------------------
def test_the_notes_index_lists_every_note_and_its_links_exist() -> None:
    index = (NOTES / "README.md").read_text()
    listed = set(re.findall(r"\]\(([\w.-]+\.md)\)", index))
    assert sorted(p.name for p in NOTES.glob("*.md") if p.name != "README.md") == sorted(listed)
    for name in ("README.md", "theory.md", "measurements.md"):
        text = (NOTES / name).read_text()
        assert missing_paths(text, NOTES) == [], name
        assert missing_anchors(text, NOTES) == [], name


def test_the_core_api_of_theory_md_runs() -> None:
    text = (NOTES / "theory.md").read_text()
    section = text.split("## The core API", 1)[1]
    block = "\n".join(line[4:] for line in section.splitlines() if line.startswith("    "))
    assert "law.step(" in block
    namespace: dict[str, Any] = {}
    exec(compile(block, "theory.md", "exec"), namespace)  # noqa: S102 - the documented snippet
    out = namespace["out"]
    assert out.tau.shape == (3,) and np.all(np.isfinite(out.tau))
    assert out.margin > 0.0


def test_the_measurement_log_has_dates_hosts_and_no_worktree_hashes() -> None:
    text = (NOTES / "measurements.md").read_text()
    for phrase in ("this round", "tried, not kept", "worktree of"):
        assert phrase not in text.lower(), phrase
    assert not re.findall(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b", text)
    hosts = set(re.findall(r"^\| ([A-Z]) \|", text, re.MULTILINE))
    rows = [line for line in text.splitlines() if line.startswith("| ")
            and not line.startswith(("| what", "| host", "|---")) and not re.match(r"\| [A-Z] \|", line)]
    assert len(rows) > 30, "the extractor found almost no rows"
    for row in rows:
        m = re.search(r"\| (20\d\d-\d\d-\d\d), ([A-Z])\b", row)
        assert m, f"a row without its date and host: {row[:80]}"
        assert m.group(2) in hosts, f"host {m.group(2)} is not described: {row[:80]}"
