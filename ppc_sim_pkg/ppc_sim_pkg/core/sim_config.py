"""The simulator's parameter set (the ``ppc_sim`` section of a preset), for the sim's modules.

:class:`SimConfig` is declared in :mod:`ppc_controller_pkg.core.preset` with the other
sections of a preset, so that ``ppc-check`` (in the controller package, which does not
import this one) parses the ``ppc_sim`` section with the same specs as the sim node and
``ppc-simulate``. The node declares its parameters from :data:`PARAMETERS` and parses them
with :data:`SIM_SECTION`.
"""

from __future__ import annotations

from ppc_controller_pkg.core.parameter_spec import ParameterSpec
from ppc_controller_pkg.core.preset import SIM_MODES, SIM_SECTION, SimConfig

MODES = SIM_MODES
PARAMETERS: tuple[ParameterSpec, ...] = SimConfig.specs()
PARAMETER_SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}

__all__ = ["MODES", "PARAMETERS", "PARAMETER_SPECS", "SIM_SECTION", "SimConfig"]
