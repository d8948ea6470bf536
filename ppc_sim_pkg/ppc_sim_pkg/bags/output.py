"""Where a new bag may be created: the overwrite policy shared by every writer of bags.

A bag is a directory (``ros2 bag record -o DIR``). An existing path is never replaced unless
the caller asks for it (``--overwrite``), and even then only when it is a bag: a directory
holding nothing but ``metadata.yaml`` and storage files (:data:`BAG_FILE_SUFFIXES`), or an
empty one. Anything else is refused, so that a wrong ``-o`` or ``--out`` cannot delete
unrelated data. Missing parent directories are created, as ``ros2 bag record`` does.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from .errors import BagWriteError

#: The file suffixes a rosbag2 directory may hold (MCAP, SQLite3 with its journals,
#: compressed storage), besides ``metadata.yaml``.
BAG_FILE_SUFFIXES = (".mcap", ".db3", ".db3-shm", ".db3-wal", ".zstd")


def is_bag_directory(path: Path) -> bool:
    """True for a directory that holds only ``metadata.yaml`` and bag storage files (or nothing)."""
    if not path.is_dir():
        return False
    return all(entry.is_file() and (entry.name == "metadata.yaml" or entry.suffix in BAG_FILE_SUFFIXES)
               for entry in path.iterdir())


def check_output(path: Path, *, overwrite: bool) -> None:
    """Refuse ``path`` as the directory of a new bag unless it may be created or replaced.

    Args:
        path: the bag directory to create.
        overwrite: an existing bag at ``path`` may be replaced.

    Raises:
        BagWriteError: ``path`` exists and ``overwrite`` is False, or it exists and is not a bag.
    """
    if not path.exists():
        return
    if not overwrite:
        raise BagWriteError(f"bag {path} exists already; pass --overwrite (overwrite=True) to replace it")
    if not is_bag_directory(path):
        foreign = sorted(e.name for e in path.iterdir()
                         if e.is_dir() or (e.name != "metadata.yaml" and e.suffix not in BAG_FILE_SUFFIXES)
                         ) if path.is_dir() else []
        what = f" (it holds {foreign[:3]})" if foreign else " (it is a file)"
        raise BagWriteError(f"{path} exists and is not a rosbag2 directory{what}; refusing to remove it")


def prepare_output(path: Path, *, overwrite: bool) -> None:
    """Make ``path`` free for a new bag: checked, an old bag removed, the parents created.

    Raises:
        BagWriteError: see :func:`check_output`; nothing is removed or created then.
    """
    check_output(path, overwrite=overwrite)
    if path.exists():
        shutil.rmtree(path)
    path.parent.mkdir(parents=True, exist_ok=True)
