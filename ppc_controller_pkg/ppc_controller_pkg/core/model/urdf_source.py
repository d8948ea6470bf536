"""Where a robot's URDF is: the package's own arm, ``package://`` URIs, the presets' real arms.

:func:`resolve_urdf` turns a URDF location as ROS writes it (a path, or
``package://<pkg>/<path>``) into a file, looked up in the ament index and then in the
``share`` folder of a cmeel prefix (where the PyPI wheel ``example-robot-data`` installs its
robots). :data:`ROBOTS` names the two real arms of the shipped presets.
"""

from __future__ import annotations

import site
import sysconfig
from dataclasses import dataclass
from pathlib import Path

from ..errors import ModelError

DEFAULT_URDF_URI = "package://ppc_controller_pkg/urdf/ppc_arm.urdf"
"""The paper's 3-DOF arm (Section IV), shipped in this package."""


def default_urdf_path() -> Path:
    """The URDF shipped with the package (``ppc_controller_pkg/urdf/ppc_arm.urdf``)."""
    return Path(__file__).resolve().parents[2] / "urdf" / "ppc_arm.urdf"


@dataclass(frozen=True)
class RobotSpec:
    """Where a known arm's URDF is and which of its frames and joints the presets use."""

    urdf: str
    ee_frame: str
    base_frame: str
    joint_names: tuple[str, ...]


ROBOTS: dict[str, RobotSpec] = {
    "panda": RobotSpec(
        "package://example-robot-data/robots/panda_description/urdf/panda.urdf",
        "panda_hand_tcp", "panda_link0", tuple(f"panda_joint{i}" for i in range(1, 8))),
    "ur5": RobotSpec(
        "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
        "tool0", "world", ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                           "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")),
}
"""The real arms of the shipped presets: the Franka Panda (7 joints, its fingers locked) and
the UR5 (6 joints), from the ``example-robot-data`` package."""


def _share_folders() -> list[Path]:
    """The ``share`` folders a ``package://`` URI may point into, ament index first."""
    folders: list[Path] = []
    roots = {sysconfig.get_paths()["purelib"], *site.getsitepackages()}
    for root in sorted(roots):
        folders.append(Path(root) / "cmeel.prefix" / "share")
    return folders


def resolve_urdf(location: str | Path) -> Path:
    """The file of a URDF location: a path, or ``package://<package>/<path in its share>``.

    A ``package://`` URI is looked up in the ament index (``ament_index_python``, when
    installed) and then in the ``cmeel.prefix/share`` folder of each site-packages folder
    (where the PyPI wheel ``example-robot-data`` installs its robots).

    Raises:
        ModelError: the file is not found (the message names every place searched).
    """
    text = str(location)
    if not text.startswith("package://"):
        path = Path(text)
        if not path.is_file():
            raise ModelError(f"URDF {path} not found")
        return path
    package, _, relative = text[len("package://"):].partition("/")
    searched: list[str] = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            candidate = Path(get_package_share_directory(package)) / relative
            searched.append(str(candidate))
            if candidate.is_file():
                return candidate
        except (PackageNotFoundError, OSError):  # not indexed, or no AMENT_PREFIX_PATH
            searched.append(f"ament index: no package {package!r}")
    except ImportError:  # pragma: no cover - ament_index_python is in the lock file
        pass
    for share in _share_folders():
        candidate = share / package / relative
        searched.append(str(candidate))
        if candidate.is_file():
            return candidate
    if package == "ppc_controller_pkg":  # this package, not installed by colcon: its own folder
        candidate = Path(__file__).resolve().parents[2] / relative
        searched.append(str(candidate))
        if candidate.is_file():
            return candidate
    raise ModelError(f"URDF {text} not found (searched: {'; '.join(searched)})")
