"""The observation layout, defined once: its size, the name and the scale of every entry.

An observation is `num_beams` lidar ranges (m; beam k at -fov/2 + k fov/num_beams about the
nose, counter-clockwise seen from above, so the first is on the right), then the command
of the last control period (forward speed m/s,
climb rate m/s, yaw change rad), then the target seen from the vehicle: heading relative to
yaw (rad, wrapped to [-pi, pi)), elevation (rad) and 3-D distance (m). The env keeps these
metric values (BUG2 and the metrics read them); networks see them times `scale(config)`,
which brings every entry to about [-1, 1].
"""

from __future__ import annotations

import math

from uavjax.envs.config import EnvConfig

COMMAND = ("prev_speed", "prev_climb", "prev_dyaw")
TARGET = ("heading", "elevation", "distance")


def size(config: EnvConfig) -> int:
    """Entries of the observation."""
    return config.num_beams + len(COMMAND) + len(TARGET)


def names(num_beams: int = 20) -> list[str]:
    """Names of the observation entries, in order."""
    return [f"lidar_{k}" for k in range(num_beams)] + list(COMMAND) + list(TARGET)


def scale(config: EnvConfig) -> tuple[float, ...]:
    """Per-entry factor that brings the metric observation to about [-1, 1]."""
    return ((1.0 / config.max_range,) * config.num_beams
            + (1.0 / config.max_speed, 1.0 / config.max_climb, 1.0 / config.max_dyaw)
            + (1.0 / math.pi, 2.0 / math.pi, 1.0 / config.max_range))
