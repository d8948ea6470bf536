"""The command-line options the offline tools share: the preset file and the command delay.

``ppc-check`` (:mod:`ppc_sim_pkg.check`) and ``ppc-simulate``
(:mod:`ppc_sim_pkg.simulate`) read the same preset (``config/*.yaml``, one file for both
nodes) and take the command delay in the same unit, so each option is declared once, here.
Its range is checked where it is used (``assess`` and the sampled runner, both
[0, :data:`~.sampled_feasibility.MAX_DELAY_SAMPLES`] periods), not by the parser.
"""

from __future__ import annotations

import argparse

DELAY_HELP = ("command delay [periods, fractions allowed]: the command answering state k "
              "applies from t_k + DELAY * period; 0 = the command applies from the start of "
              "the period (lockstep), 1 = one period late; a realtime loop on this machine "
              "needs about 0.5-1")
"""The help of ``--delay``."""


def add_params_option(parser: argparse.ArgumentParser) -> None:
    """Add the required ``--params``: the preset YAML to read."""
    parser.add_argument("--params", required=True, help="params YAML (config/*.yaml)")


def add_delay_option(parser: argparse.ArgumentParser, *, scope: str = "") -> None:
    """Add ``--delay``: the command delay [periods, fractions allowed], default 0 (lockstep).

    Args:
        parser: the tool's parser.
        scope: a prefix of the help naming where the option applies (``"sampled mode: "``).
    """
    parser.add_argument("--delay", type=float, default=0.0, help=scope + DELAY_HELP)
