"""Reading ROS 2 params files (``node_name: ros__parameters: {...}``) without ROS.

The offline runner, ``ppc-check`` and the demo read the same ``config/*.yaml`` that the
nodes get through ``--ros-args --params-file``; this module returns each node's section.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .errors import ParameterError


def load_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Map each node name of a ROS 2 params file to its ``ros__parameters`` dict.

    A leading ``/`` of a node name is dropped; a ``/**`` wildcard section is merged
    under every named node, as the ROS parser does.

    Raises:
        ParameterError: when the file is missing or is not a ROS 2 params file.
    """
    p = Path(path)
    if not p.is_file():
        raise ParameterError(f"params file {p} not found")
    try:
        raw = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ParameterError(f"params file {p} is not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise ParameterError(f"params file {p} must map node names to ros__parameters")
    sections: dict[str, dict[str, Any]] = {}
    for node, body in raw.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ParameterError(f"section {node!r} of {p} has no ros__parameters")
        params = body["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParameterError(f"ros__parameters of {node!r} in {p} must be a mapping")
        sections[str(node).lstrip("/")] = dict(params)
    wildcard = sections.pop("**", {})
    return {name: {**wildcard, **params} for name, params in sections.items()}


def node_section(path: str | Path, node: str) -> dict[str, Any]:
    """The parameters of ``node`` in the params file (empty when the file has no section)."""
    return load_params_file(path).get(node, {})
