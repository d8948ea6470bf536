"""Reading ROS 2 params files (``node_name: ros__parameters: {...}``) without ROS.

The offline runner, ``ppc-check`` and the demo read the same ``config/*.yaml`` that the
nodes get through ``--ros-args --params-file``; this module returns each node's section,
read as the ROS parser (rcl_yaml_param_parser) reads it where PyYAML's YAML 1.1 rules
differ: ``1e-4`` is a number (PyYAML alone makes it the string ``'1e-4'``), and a nested
mapping is a parameter namespace (``a: {b: 1}`` is the parameter ``a.b``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from ..errors import ParameterError

_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")


# PyYAML's safe loader that also reads ``1e-4`` (an exponent, no dot) as a float. (Made with
# type(): PyYAML has no type hints, and mypy --strict refuses a class statement on Any.)
_RosParamsLoader: Any = type("_RosParamsLoader", (yaml.SafeLoader,), {})
_RosParamsLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", _FLOAT, list("-+0123456789"))


def _flatten(params: dict[Any, Any], prefix: str = "") -> dict[str, Any]:
    """``{a: {b: 1}}`` as ``{"a.b": 1}``: nested mappings are parameter namespaces."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def load_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Map each node name of a ROS 2 params file to its ``ros__parameters`` dict.

    A leading ``/`` of a node name is dropped; a ``/**`` wildcard section is merged
    into every named node in file order, as rcl merges a node's overrides: a key of a
    section below another overrides that section's (a ``/**`` after ``ppc_sim`` wins).

    Raises:
        ParameterError: when the file is missing or is not a ROS 2 params file.
    """
    p = Path(path)
    if not p.is_file():
        raise ParameterError(f"params file {p} not found")
    try:
        raw = yaml.load(p.read_text(), Loader=_RosParamsLoader)
    except yaml.YAMLError as exc:
        raise ParameterError(f"params file {p} is not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise ParameterError(f"params file {p} must map node names to ros__parameters")
    in_order: list[tuple[str, dict[str, Any]]] = []
    for node, body in raw.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ParameterError(f"section {node!r} of {p} has no ros__parameters")
        params = body["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParameterError(f"ros__parameters of {node!r} in {p} must be a mapping")
        in_order.append((str(node).lstrip("/"), _flatten(params)))
    sections: dict[str, dict[str, Any]] = {}
    for name in (n for n, _ in in_order if n != "**"):
        sections[name] = {}
        for node, params in in_order:
            if node in ("**", name):
                sections[name].update(params)
    return sections


def node_section(path: str | Path, node: str) -> dict[str, Any]:
    """The parameters of ``node`` in the params file (empty when the file has no section)."""
    return load_params_file(path).get(node, {})
