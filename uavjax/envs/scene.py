"""Loading and checking the MJCF scenes under mjcf/ (docs/design.md, "Worlds")."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import mujoco

from uavjax.errors import UsageError

BODY = "quadrotor"
LIDAR_SITE = "lidar"


def mjcf_dir() -> Path:
    """The folder holding quadrotor.xml and scenario_*.xml."""
    # Editable installs and source checkouts: the top-level mjcf/ beside the package.
    repo = Path(__file__).resolve().parents[2] / "mjcf"
    if (repo / "quadrotor.xml").exists():
        return repo
    return Path(str(importlib.resources.files("uavjax.mjcf")))


def scene_path(scenario: int) -> Path:
    return mjcf_dir() / f"scenario_{scenario}.xml"


def load_model(path: str | Path) -> mujoco.MjModel:
    """The compiled scene; a missing or malformed file is a one-line ValueError."""
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"MJCF file not found: {path}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:  # MuJoCo's parse and compile errors
        first = str(err).strip().splitlines()
        raise UsageError(f"malformed MJCF {path}: {first[0] if first else err}") from None
    check_model(model, path)
    return model


def check_model(model: mujoco.MjModel, path: str | Path = "<model>") -> None:
    """What the environment relies on: the vehicle body, its lidar site, a material per geom."""
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY) < 0:
        raise UsageError(f"MJCF {path} has no body named {BODY!r}")
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, LIDAR_SITE) < 0:
        raise UsageError(f"MJCF {path} has no site named {LIDAR_SITE!r}")
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY)
    if model.jnt_type[model.body_jntadr[body]] != mujoco.mjtJoint.mjJNT_FREE:
        raise UsageError(f"MJCF {path}: body {BODY!r} needs a free joint")
    if model.nmat == 0:
        raise UsageError(f"MJCF {path} defines no material; mjx.ray needs at least one")
    bad = [i for i in range(model.ngeom) if model.geom_type[i] == mujoco.mjtGeom.mjGEOM_CYLINDER
           and model.geom_bodyid[i] != body]
    if bad:
        raise UsageError(f"MJCF {path}: mjx.ray cannot see cylinder geoms ({len(bad)} found); "
                         "use capsules or boxes for obstacles")
