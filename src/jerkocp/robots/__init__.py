"""Robot models: the paper's Appendix A arm and the URDFs of ``example-robot-data``.

``appendix_a()`` builds the six-axis robot of the paper from the URDF shipped in this
package (its geometry choices are documented in the file and in docs/robot-model.md);
``load(name)`` loads ``"ur5"``, ``"ur10"``, ``"panda"`` (fingers locked) or any URDF
path. Only models whose joints are all one-degree-of-freedom revolute, continuous or
prismatic joints are accepted (``jerkocp.dynamics.JOINT_TYPES``): the planner's node
values are joint coordinates, a continuous joint's angle unbounded.
"""

from __future__ import annotations

import os
import sysconfig
from importlib import resources
from pathlib import Path

from ..dynamics import check_joints

__all__ = ["appendix_a", "load", "urdf_path", "example_robot_data_dir", "NAMES"]

#: example-robot-data URDFs by name (relative to its ``robots`` folder)
_ERD = {
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
}
NAMES = ("appendix_a",) + tuple(_ERD)


def urdf_path(name: str) -> Path:
    """The URDF file of a named robot."""
    if name == "appendix_a":
        return Path(str(resources.files(__name__).joinpath("appendix_a.urdf")))
    if name not in _ERD:
        raise ValueError(f"unknown robot {name!r}; known: {', '.join(NAMES)}, "
                         "or a path to a URDF file.")
    return example_robot_data_dir() / _ERD[name]


def example_robot_data_dir() -> Path:
    """The ``robots`` folder that the ``example-robot-data`` wheel installs (it ships the
    URDFs under ``cmeel.prefix/share/example-robot-data/robots`` but no Python loader)."""
    env = os.environ.get("EXAMPLE_ROBOT_DATA_DIR")
    candidates = [Path(env)] if env else []
    for key in ("purelib", "platlib"):
        base = Path(sysconfig.get_paths()[key])
        candidates.append(base / "cmeel.prefix" / "share" / "example-robot-data" / "robots")
    for c in candidates:
        if c.is_dir():
            return c
    raise FileNotFoundError(
        "example-robot-data's URDFs were not found (install the `example-robot-data` "
        "wheel, or set EXAMPLE_ROBOT_DATA_DIR to its robots folder)."
    )


def appendix_a():
    """The six-axis robot of the paper's Appendix A as a ``pinocchio.Model``.

    Masses, centres of gravity and principal inertias are Appendix A's (SI units);
    joint axes and origins, mounting and gravity are documented in the URDF and in
    docs/robot-model.md.

    Examples
    --------
    >>> import jerkocp as jk
    >>> m = jk.robots.appendix_a()
    >>> m.nq, round(sum(m.inertias[i].mass for i in range(1, 7)), 3)
    (6, 1194.454)
    """
    import pinocchio as pin

    return check_joints(pin.buildModelFromUrdf(str(urdf_path("appendix_a"))), "appendix_a")


def load(name):
    """A ``pinocchio.Model`` by name (``"appendix_a"``, ``"ur5"``, ``"ur10"``,
    ``"panda"``) or from a URDF path.

    The Panda's two finger joints are locked at zero (7 joints remain). ``ValueError``
    for an unknown name or a URDF with joints the planner cannot handle (floating,
    spherical, planar...); ``FileNotFoundError`` for a missing file.
    """
    import pinocchio as pin

    if not isinstance(name, (str, os.PathLike)):
        raise TypeError("`name` must be a robot name or a path to a URDF file.")
    text = os.fspath(name)
    if text == "appendix_a":
        return appendix_a()
    if text in _ERD:
        model = pin.buildModelFromUrdf(str(urdf_path(text)))
        if text == "panda":
            lock = [model.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
            model = pin.buildReducedModel(model, lock, pin.neutral(model))
        return check_joints(model, text)
    path = Path(text)
    if path.suffix.lower() != ".urdf" and not path.exists():
        raise ValueError(f"unknown robot {text!r}; known: {', '.join(NAMES)}, "
                         "or a path to a URDF file.")
    if not path.is_file():
        raise FileNotFoundError(f"no URDF file at {text!r}.")
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"{text}: not a valid URDF ({exc}).") from None
    return check_joints(model, text)
