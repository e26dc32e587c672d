"""uavjax: mapless 3-D quadrotor navigation with deep RL, in JAX + MuJoCo MJX."""

import contextlib as _contextlib
import io as _io
import os as _os
import sys as _sys

# Videos (uavjax.video) render offscreen; on a headless Linux machine (no display, no
# MUJOCO_GL chosen) MuJoCo's renderer needs EGL or OSMesa, which MuJoCo picks at its
# import: the first whose library is installed.
if (_sys.platform.startswith("linux") and "MUJOCO_GL" not in _os.environ
        and not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY")):
    import ctypes.util as _ctypes_util

    for _lib, _backend in (("EGL", "egl"), ("OSMesa", "osmesa")):
        if _ctypes_util.find_library(_lib):
            _os.environ["MUJOCO_GL"] = _backend
            break

# mujoco.mjx prints "Failed to import warp" on import when the optional (GPU-only) Warp
# backend is absent; uavjax uses the JAX backend, so that line is only noise.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

__version__ = "0.1.0"


def __getattr__(name: str):
    # `uavjax.load_policy(run_dir)`, imported on first use so `import uavjax` stays light.
    if name == "load_policy":
        from uavjax.policy import load_policy

        return load_policy
    raise AttributeError(f"module 'uavjax' has no attribute {name!r}")


__all__ = ["load_policy"]
