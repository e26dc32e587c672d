"""uavjax: mapless 3-D quadrotor navigation with deep RL, in JAX + MuJoCo MJX."""

import contextlib as _contextlib
import io as _io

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
