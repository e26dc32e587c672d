"""uavjax: mapless 3-D quadrotor navigation with deep RL, in JAX + MuJoCo MJX."""

import contextlib as _contextlib
import io as _io

# mujoco.mjx prints "Failed to import warp" on import when the optional (GPU-only) Warp
# backend is absent; uavjax uses the JAX backend, so that line is only noise.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

__version__ = "0.1.0"
