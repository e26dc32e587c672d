"""Low-level quadrotor controller, run at every physics step (docs/design.md, "Vehicle").

It stands in for the Lee geometric controller of RotorS: a world-frame velocity set-point
and a yaw set-point become a desired acceleration (velocity P gain, gravity compensation and
a feed-forward of the still-air drag), then a desired attitude and collective thrust, then
body torques (attitude PD on SO(3)), then rotor thrusts through the inverse mixer, clipped to
the actuator range. The mixer is derived from the MuJoCo model itself (rotor site positions
and actuator gears), so changing the MJCF changes the controller consistently.
"""

from __future__ import annotations

import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from uavjax.envs.config import EnvConfig
from uavjax.errors import UsageError


@struct.dataclass
class ControllerParams:
    mass: float
    gravity: float
    inertia: jnp.ndarray  # (3,) body principal inertia
    vel_gain: float
    drag_ff: float  # wind_drag / mass: feed-forward of the still-air drag at the set-point
    att_kp: jnp.ndarray  # (3,) attitude stiffness, 1/s^2
    att_kd: jnp.ndarray  # (3,) attitude damping, 1/s
    mixer_inv: jnp.ndarray  # (4, 4): [thrust, tau_x, tau_y, tau_z] -> rotor thrusts
    thrust_max: float  # per rotor
    yaw_moment: float  # |yaw torque| per N of rotor thrust
    max_tilt: float  # rad


def make_controller_params(
    mj_model: mujoco.MjModel, body_id: int, cfg: EnvConfig
) -> ControllerParams:
    """Controller constants from the model (mass, inertia, rotor layout) and the config."""
    if not np.allclose(mj_model.body_iquat[body_id], [1, 0, 0, 0]):
        raise UsageError("the quadrotor body's inertia frame must be aligned with the body")
    nu = mj_model.nu
    if nu != 4:
        raise UsageError(f"the quadrotor needs 4 rotor actuators, the model has {nu}")
    # Body-frame wrench [Fz, tau_x, tau_y, tau_z] per unit of each rotor's control.
    alloc = np.zeros((4, 4))
    for i in range(nu):
        if mj_model.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_SITE:
            raise UsageError(f"actuator {i} must act on a rotor site")
        site = mj_model.actuator_trnid[i, 0]
        if mj_model.site_bodyid[site] != body_id:
            raise UsageError(f"actuator {i}'s site is not on the quadrotor body")
        gear = mj_model.actuator_gear[i]
        quat = mj_model.site_quat[site]
        if not np.allclose(quat, [1, 0, 0, 0]) or not np.allclose(gear[[0, 1, 3, 4]], 0):
            raise UsageError(f"actuator {i} must push along the body z axis")
        px, py = mj_model.site_pos[site][:2] - mj_model.body_ipos[body_id][:2]
        alloc[:, i] = [gear[2], py * gear[2], -px * gear[2], gear[5]]
    ctrl_hi = mj_model.actuator_ctrlrange[:, 1]
    inertia = jnp.asarray(mj_model.body_inertia[body_id], jnp.float32)
    w_att, w_yaw = cfg.att_freq, cfg.yaw_freq
    return ControllerParams(
        mass=float(mj_model.body_subtreemass[body_id]),
        gravity=float(-mj_model.opt.gravity[2]),
        inertia=inertia,
        vel_gain=cfg.vel_gain,
        drag_ff=cfg.wind_drag / float(mj_model.body_subtreemass[body_id]),
        att_kp=jnp.array([w_att**2, w_att**2, w_yaw**2], jnp.float32),
        att_kd=jnp.array([1.8 * w_att, 1.8 * w_att, 2.0 * w_yaw], jnp.float32),
        mixer_inv=jnp.asarray(np.linalg.inv(alloc), jnp.float32),
        thrust_max=float(ctrl_hi.min()),
        yaw_moment=float(np.abs(alloc[3]).min()),
        max_tilt=float(np.deg2rad(cfg.max_tilt_deg)),
    )


def quat_to_mat(q: jnp.ndarray) -> jnp.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def yaw_of(q: jnp.ndarray) -> jnp.ndarray:
    """Heading (rotation about world z) of a quaternion (w, x, y, z)."""
    w, x, y, z = q
    return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def rotor_thrusts(
    p: ControllerParams,
    quat: jnp.ndarray,
    vel: jnp.ndarray,
    ang_vel: jnp.ndarray,
    vel_sp: jnp.ndarray,
    yaw_sp: jnp.ndarray,
    yaw_rate: jnp.ndarray = 0.0,
) -> jnp.ndarray:
    """Rotor thrusts (4,) that track a world velocity set-point and a yaw set-point.

    quat: body orientation (w, x, y, z); vel: world linear velocity; ang_vel: body-frame
    angular velocity (MuJoCo's free-joint qvel[3:6]); yaw_rate: feed-forward of the yaw
    set-point's rate in rad/s.
    """
    # Desired acceleration: velocity P loop, still-air drag feed-forward, gravity.
    acc = p.vel_gain * (vel_sp - vel) + p.drag_ff * vel_sp
    # Tilt limit: horizontal acceleration at most g tan(max_tilt).
    acc_xy = acc[:2]
    lim = p.gravity * jnp.tan(p.max_tilt)
    norm_xy = jnp.linalg.norm(acc_xy)
    acc_xy = acc_xy * jnp.minimum(1.0, lim / jnp.maximum(norm_xy, 1e-9))
    force = p.mass * jnp.concatenate([acc_xy, acc[2:] + p.gravity])
    force = force.at[2].set(jnp.maximum(force[2], 0.1 * p.mass * p.gravity))

    rot = quat_to_mat(quat)
    thrust = jnp.dot(force, rot[:, 2])
    # Desired attitude: body z along the force, heading at the yaw set-point.
    b3 = force / jnp.linalg.norm(force)
    b1c = jnp.array([jnp.cos(yaw_sp), jnp.sin(yaw_sp), 0.0])
    b2 = jnp.cross(b3, b1c)
    b2 = b2 / jnp.linalg.norm(b2)
    b1 = jnp.cross(b2, b3)
    rot_d = jnp.stack([b1, b2, b3], axis=1)
    err = rot_d.T @ rot - rot.T @ rot_d
    e_rot = 0.5 * jnp.array([err[2, 1], err[0, 2], err[1, 0]])
    # Desired body rate: the yaw rate about the desired z axis, seen in the body frame.
    ang_vel_d = (rot.T @ b3) * yaw_rate
    torque = p.inertia * (-p.att_kp * e_rot - p.att_kd * (ang_vel - ang_vel_d))
    torque = torque + jnp.cross(ang_vel, p.inertia * ang_vel)
    # Yaw has the least authority: clip it to what the rotors can give at this thrust, with
    # a margin for roll and pitch, so saturation never costs lift or attitude.
    tmax = p.thrust_max
    yaw_lim = 0.7 * p.yaw_moment * jnp.maximum(2 * jnp.minimum(thrust, 2 * tmax) - thrust, 0.0)
    torque = torque.at[2].set(jnp.clip(torque[2], -yaw_lim, yaw_lim))
    u = p.mixer_inv @ jnp.concatenate([thrust[None], torque])
    return jnp.clip(u, 0.0, tmax)
