"""The shipped presets, for the tests: their paths and their validated controller sets."""

from __future__ import annotations

from pathlib import Path

from ppc_controller_pkg.core.controller_config import ControllerConfig, split_parameters
from ppc_controller_pkg.core.params_file import load_params_file

CONFIG = Path(__file__).resolve().parent.parent / "config"
PRESETS = ("paper_t1", "paper_t2", "paper_t1_1khz", "paper_t2_1khz")


def preset_config(name: str) -> ControllerConfig:
    """The law parameters of ``config/<name>.yaml`` as a validated :class:`ControllerConfig`."""
    law, _ = split_parameters(load_params_file(CONFIG / f"{name}.yaml")["ppc_controller"])
    return ControllerConfig.from_parameters(law)
