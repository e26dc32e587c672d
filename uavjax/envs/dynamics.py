"""Dynamics randomisation: another vehicle at every reset (EnvConfig's "dynamics
randomisation" fields, all off by default).

Where any range is set, every env draws its vehicle at every reset, uniformly from each
range, on a stream of its own (so a seed's wind and targets are the nominal env's), and
keeps it for the episode in `info["vehicle"]`:

- `mass_scale` scales the body's mass and inertia (a heavier build of the same frame);
  `inertia_scale` the inertia alone; `com_offset` c moves the centre of mass by a draw
  from [-c, c] per axis (m).
- `motor_scale` scales the thrust (and the rotor drag torque) per unit of command, the
  motor constant: the maximum thrust scales with it.
- `rotor_tau` is the rotors' time constant (s): each rotor's thrust follows its command
  through a first-order lag, from hover thrust at the reset.
- `drag_scale` scales the linear aerodynamic drag (wind_drag); `wind_sigma_scale` the
  OU wind's sigma.
- `vel_gain_scale` scales the velocity loop's gain.
- `latency` k (physics steps of physics_dt, up to one control period) delays the new
  set-point: for the first k physics steps of a control period the vehicle flies the
  previous one.

The vehicle's mass, inertia, centre of mass and motor constant are written into that env's
MJX model (`model`), so one compiled step serves every draw. The flight controller knows
the vehicle only as a flight stack's hover-thrust estimate does: its thrust scale follows
mass / motor constant (a heavier vehicle or weaker motors get the throttle that holds
them), while its inertia, rotor layout, centre of mass, drag feed-forward and thrust limit
stay the nominal vehicle's. With every range off the env is the nominal env bit for bit.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from uavjax.envs.config import EnvConfig
from uavjax.envs.controller import ControllerParams

# EnvConfig's ranges (lo, hi) and their off values; com_offset is a half-width (m).
RANGES = {"mass_scale": (1.0, 1.0), "inertia_scale": (1.0, 1.0), "motor_scale": (1.0, 1.0),
          "rotor_tau": (0.0, 0.0), "drag_scale": (1.0, 1.0), "vel_gain_scale": (1.0, 1.0),
          "latency": (0, 0), "wind_sigma_scale": (1.0, 1.0)}
FIELDS = (*RANGES, "com_offset")
STREAM = 0xD7_4A_11C5  # the draws' own random stream, folded out of the reset's key


def active(config: EnvConfig) -> bool:
    """Whether any range is set (the env then draws a vehicle at every reset)."""
    from uavjax.envs import variation  # (it reads RANGES and FIELDS from here)

    return not variation.on(config).isdisjoint(FIELDS)


def ranges(config: EnvConfig) -> dict:
    """The ranges that `config` sets (for a policy's metadata); empty where none is."""
    out = {k: list(getattr(config, k)) for k, off in RANGES.items()
           if tuple(getattr(config, k)) != off}
    return out | ({"com_offset": config.com_offset} if config.com_offset else {})


def draw(rng: jax.Array, config: EnvConfig) -> dict:
    """One env's vehicle: a draw from every range (a range (a, a) gives a), from the
    reset's key `rng` folded into the draws' stream."""
    keys = jax.random.split(jax.random.fold_in(rng, STREAM), len(FIELDS))
    out = {}
    for k, name in zip(keys, RANGES):
        lo, hi = getattr(config, name)
        if name == "latency":
            out[name] = jax.random.randint(k, (), lo, hi + 1, jnp.int32)
        else:
            out[name] = jax.random.uniform(k, (), jnp.float32, lo, hi)
    c = config.com_offset
    out["com_offset"] = jax.random.uniform(keys[-1], (3,), jnp.float32, -c, c)
    return out


def model(base: mjx.Model, vehicle: dict, body: int) -> mjx.Model:
    """`base` with the vehicle's mass, inertia, centre of mass and motor constant."""
    s = vehicle["mass_scale"]
    extra = base.body_mass[body] * (s - 1)  # the world's subtree carries the vehicle too
    return base.replace(
        body_mass=base.body_mass.at[body].multiply(s),
        body_subtreemass=base.body_subtreemass.at[body].multiply(s).at[0].add(extra),
        body_inertia=base.body_inertia.at[body].multiply(s * vehicle["inertia_scale"]),
        body_ipos=base.body_ipos.at[body].add(vehicle["com_offset"]),
        actuator_gear=base.actuator_gear * vehicle["motor_scale"],
    )


def controller(p: ControllerParams, vehicle: dict) -> ControllerParams:
    """The flight controller of the vehicle: its hover-thrust estimate (mass / motor
    constant) and its velocity gain; everything else the nominal vehicle's."""
    return p.replace(mass=p.mass * vehicle["mass_scale"] / vehicle["motor_scale"],
                     vel_gain=p.vel_gain * vehicle["vel_gain_scale"])


def hover_ctrl(p: ControllerParams) -> jnp.ndarray:
    """Rotor commands (4,) that hold the vehicle of controller `p` (`controller`) level."""
    return p.mixer_inv @ jnp.array([p.mass * p.gravity, 0.0, 0.0, 0.0])


def lag(ctrl: jnp.ndarray, command: jnp.ndarray, tau: jnp.ndarray, dt: float) -> jnp.ndarray:
    """One physics step of the rotors' first-order lag from `ctrl` towards `command`."""
    alpha = jnp.where(tau > 0, -jnp.expm1(-dt / jnp.maximum(tau, 1e-9)), 1.0)
    return ctrl + alpha * (command - ctrl)


def setpoints(new: tuple, old: jnp.ndarray, k: jnp.ndarray, step: jnp.ndarray,
              dt: float) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """(velocity set-point, yaw set-point, yaw rate) at physics step `step` (1-based) of a
    control period under latency `k`: the previous period's `old` ([vx, vy, vz, yaw, yaw
    rate], its yaw ramp going on) for the first k steps, then the new (vel_sp, yaw_sp,
    yaw_rate) with its yaw ramp starting when it applies."""
    vel_sp, yaw_sp, yaw_rate = new
    late = step <= k
    t = step * dt
    return (jnp.where(late, old[:3], vel_sp),
            jnp.where(late, old[3] + old[4] * t, yaw_sp + yaw_rate * (t - k * dt)),
            jnp.where(late, old[4], yaw_rate))


def carried(new: tuple, k: jnp.ndarray, ctrl_dt: float, dt: float) -> jnp.ndarray:
    """The set-point [vx, vy, vz, yaw, yaw rate] that goes on into the next control period
    under latency `k`: the new one with its yaw ramp where the period left it."""
    vel_sp, yaw_sp, yaw_rate = new
    yaw_end = yaw_sp + yaw_rate * (ctrl_dt - k * dt)
    return jnp.concatenate([vel_sp, jnp.stack([yaw_end, yaw_rate])])
