"""The shipped presets, for the tests: their paths and their validated controller sets."""

from __future__ import annotations

from pathlib import Path

from ppc_controller_pkg.core.law.controller_config import ControllerConfig
from ppc_sim_pkg.core.preset import load_preset

CONFIG = Path(__file__).resolve().parent.parent / "config"
PRESETS = ("paper_t1", "paper_t2", "paper_t1_1khz", "paper_t2_1khz")


def preset_config(name: str) -> ControllerConfig:
    """The law parameters of ``config/<name>.yaml`` as a validated :class:`ControllerConfig`."""
    return load_preset(CONFIG / f"{name}.yaml").controller


def edited_preset(name: str, old: str, new: str, path: Path) -> Path:
    """``config/<name>.yaml`` with its one line ``old`` replaced by ``new``, written to ``path``."""
    text = (CONFIG / f"{name}.yaml").read_text()
    assert old in text, f"{name}.yaml has no line {old.strip()!r}"
    path.write_text(text.replace(old, new))
    return path
