"""Where a tool may write its results, checked before the work that produces them.

A campaign, a search or an analysis can run for minutes; a path it cannot write is bad input
and is refused before that work starts (exit 2 in every tool), not discovered at the end.
Whether a directory takes a new file is found out by making one there and removing it at
once (``os.access`` says yes to root on a read-only file system such as ``/proc``). The
check leaves nothing behind: a refused command changes nothing on disk.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ppc_controller_pkg.core.errors import ParameterError


def check_writable(path: str | Path, *, option: str, directory: bool) -> Path:
    """``path`` as a place the tool can write: a directory to fill, or a file to write.

    A directory (``directory``): an existing one must take a new file; a missing one is
    made at writing time with its parents, so its nearest existing ancestor must be a
    directory that takes one. A file: not a directory, its directory existing (nothing
    makes it) and taking a new file, and an existing file writable.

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
    if directory:
        if out.exists() and not out.is_dir():
            raise ParameterError(f"{option} {out} exists and is not a directory")
        target = out if out.exists() else _nearest_existing(out)
        if not target.is_dir():
            raise ParameterError(f"{option} {out} cannot be created: {target} is not a directory")
        why = _cannot_create_in(target)
        if why is not None:
            raise ParameterError(f"{option} {out}: {target} is not writable ({why})" if target == out
                                 else f"{option} {out} cannot be created: {target} is not "
                                      f"writable ({why})")
        return out
    parent = out.parent
    if out.is_dir():
        raise ParameterError(f"{option} {str(out)!r} is a directory; give a file path")
    if not parent.is_dir():
        raise ParameterError(f"{option} {str(out)!r}: its directory {str(parent)!r} does not "
                             f"exist")
    if out.exists() and not os.access(out, os.W_OK):
        raise ParameterError(f"{option} {str(out)!r} exists and is not writable")
    why = _cannot_create_in(parent)
    if why is not None:
        raise ParameterError(f"{option} {str(out)!r}: cannot create a file in {str(parent)!r} "
                             f"({why})")
    return out


def _nearest_existing(path: Path) -> Path:
    """The nearest ancestor of ``path`` that exists (the root at worst)."""
    ancestor = path.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    return ancestor


def _cannot_create_in(directory: Path) -> str | None:
    """Why no file can be made in ``directory`` (a probe made and removed), or None."""
    try:
        handle, probe = tempfile.mkstemp(prefix=".ppc-probe.", dir=directory)
    except OSError as exc:
        return str(exc.strerror or exc)
    os.close(handle)
    os.unlink(probe)
    return None
