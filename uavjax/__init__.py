"""uavjax: mapless 3-D quadrotor navigation with deep RL, in JAX + MuJoCo MJX."""

__version__ = "0.1.0"
