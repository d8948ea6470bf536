"""Where a tool may write its results, checked before the work that produces them.

A campaign, a search or an analysis can run for minutes; a path it cannot write is bad input
and is refused before that work starts (exit 2 in every tool), not discovered at the end.
The check creates nothing: a refused command changes nothing on disk.
"""

from __future__ import annotations

import os
from pathlib import Path

from ppc_controller_pkg.core.errors import ParameterError


def check_writable(path: str | Path, *, option: str, directory: bool) -> Path:
    """``path`` as a place the tool can write: a directory to fill, or a file to write.

    An existing ``path`` must be a directory (``directory``) or not one (a file, replaced).
    A missing one is creatable when its nearest existing ancestor is a directory this
    process may write into (the missing parents are created at writing time).

    Args:
        path: the output path as given.
        option: the option's name for the message (``--out``).
        directory: the output is a directory (else a file).

    Returns:
        ``path`` as a :class:`Path`.

    Raises:
        ParameterError: naming ``option``, the path and why it cannot be written.
    """
    out = Path(path)
    if out.exists():
        if directory and not out.is_dir():
            raise ParameterError(f"{option} {out} exists and is not a directory")
        if not directory and out.is_dir():
            raise ParameterError(f"{option} {out} is a directory; give a file name")
        target = out if directory else out.parent
        if not os.access(target, os.W_OK | os.X_OK):
            raise ParameterError(f"{option} {out}: {target} is not writable")
        return out
    ancestor = out.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ParameterError(f"{option} {out} cannot be created: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ParameterError(f"{option} {out} cannot be created: {ancestor} is not writable")
    return out
