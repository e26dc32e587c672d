"""Mapless 3-D quadrotor navigation in MJX: the paper's two tasks in its two worlds.

Pure `reset(rng) -> State` and `step(state, action) -> State` (brax's `Env` interface, in
the style of mujoco_playground's `MjxEnv`). One control step: scale the action to a velocity
and yaw set-point, run `substeps` physics steps of `mjx.step` under the
low-level controller and the wind drag (`lax.scan`), advance the OU wind, scan the lidar,
then reward and termination (docs/design.md has the numbers). Under dynamics randomisation
each env flies the vehicle it drew at its reset (`uavjax.envs.dynamics`). Time limits,
vectorisation and auto-reset are wrappers (`uavjax.envs.wrappers`).
"""

from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
from brax.envs import base as brax_base
from flax import struct
from mujoco import mjx

from uavjax.envs import (
    controller,
    dynamics,
    faults,
    lidar,
    observation,
    scene,
    variation,
    wind,
    worlds,
)
from uavjax.envs.config import (
    OBSTACLE_CLEARANCE,
    RISER_CENTRES,
    RISER_CLEARANCE,
    START_CLEARANCE,
    WAYPOINTS,
    EnvConfig,
)

# Candidates drawn per rejection-sampled target; P(all rejected) < 1e-17.
_CANDIDATES = 32
# Points along a start-target segment where `blocked_targets` looks for an obstacle.
_SEGMENT_POINTS = 32
# MJX's step and kinematics, jitted once for the process: JAX keeps a jitted function's
# trace by the types of its arguments, so every program that steps or resets an env of one
# scene (a training chunk, an evaluation's flight, the wrapped env's step) reuses one trace
# of MJX's Python instead of tracing it anew; XLA inlines them into each program.
_mjx_step = jax.jit(mjx.step)
_mjx_kinematics = jax.jit(mjx.kinematics)


@struct.dataclass
class State(brax_base.State):
    """brax's State: `pipeline_state` (alias `data`) is the `mjx.Data`; `info` holds the
    target, waypoint index, wind velocity, previous action and rng (and, once wrapped, the
    episode step `steps` and `truncation`)."""

    @property
    def data(self) -> mjx.Data:
        return self.pipeline_state


def wrap_angle(a: jnp.ndarray) -> jnp.ndarray:
    """Angle wrapped to [-pi, pi)."""
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


def target_features(rel: jnp.ndarray, yaw: jnp.ndarray) -> jnp.ndarray:
    """The observation's target entries (uavjax.envs.observation.TARGET) of a target at
    world-frame offset `rel` (..., 3) from a vehicle of heading `yaw` (...): heading
    relative to yaw, elevation and 3-D distance, (..., 3)."""
    heading = wrap_angle(jnp.arctan2(rel[..., 1], rel[..., 0]) - yaw)
    elevation = jnp.arctan2(rel[..., 2], jnp.linalg.norm(rel[..., :2], axis=-1))
    return jnp.stack([heading, elevation, jnp.linalg.norm(rel, axis=-1)], axis=-1)


class UAVNavEnv(brax_base.Env):
    """Quadrotor flying to targets with 20 lidar ranges and the target's relative position."""

    def __init__(self, config: EnvConfig):
        self.config = config
        mj_model = scene.load_model(config.xml_path or scene.scene_path(config.scenario))
        mj_model.opt.timestep = config.physics_dt
        self._mj_model = mj_model
        self._mjx_model = mjx.put_model(mj_model)
        self._body = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, scene.BODY)
        self._site = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, scene.LIDAR_SITE)
        joint = mj_model.body_jntadr[self._body]
        self._qadr = int(mj_model.jnt_qposadr[joint])
        self._dadr = int(mj_model.jnt_dofadr[joint])
        self._ctrl = controller.make_controller_params(mj_model, self._body, config)
        self._beams = lidar.beam_directions(config.num_beams, config.lidar_fov_deg)
        self._random = config.scenario == "random"
        self._slots = worlds.slot_ids(mj_model) if self._random else None
        self._waypoints = (jnp.asarray(WAYPOINTS[config.scenario], jnp.float32)
                           if config.task == "waypoint" else None)
        self._num_targets = (config.nav_targets if config.task == "nav"
                             else len(WAYPOINTS[config.scenario]))
        self._data0 = mjx.make_data(self._mjx_model)
        # What the programs compute under the faults and ranges (their values may be
        # traced: `varied`)
        self._on = variation.on(config)
        self._randomised = dynamics.active(config)
        self._faulty = faults.active(config)

    # brax Env interface -------------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return observation.size(self.config)

    @property
    def action_size(self) -> int:
        return 3

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        """Control period in s."""
        return self.config.ctrl_dt

    @property
    def episode_length(self) -> int:
        """Time limit in control steps (applied by the episode wrapper)."""
        return self.config.time_limit

    @property
    def mj_model(self) -> mujoco.MjModel:
        return self._mj_model

    @property
    def mjx_model(self) -> mjx.Model:
        return self._mjx_model

    @property
    def controller_params(self) -> controller.ControllerParams:
        """Constants of the low-level controller (mass, gains, mixer), derived from the model."""
        return self._ctrl

    @property
    def num_targets(self) -> int:
        """Targets per episode: `nav_targets` (nav) or the scenario's waypoint count."""
        return self._num_targets

    def varied(self, values: dict) -> UAVNavEnv:
        """This env reading `values` (uavjax.envs.variation.values, or tracers of them in a
        compiled program) for its sensor faults and dynamics ranges; what it computes is
        this env's, so the values must set the same of them on (variation.structure)."""
        out = copy.copy(self)
        out.config = variation.replace(self.config, values)
        return out

    def model(self, info: dict) -> mjx.Model:
        """The MJX model of one env: in a random world, with that env's obstacle layout
        (`info["layout"]`, uavjax.envs.worlds) in its geom_pos and geom_size; under
        dynamics randomisation, with that env's vehicle (`info["vehicle"]`,
        uavjax.envs.dynamics)."""
        model = self._mjx_model
        if self._random:
            pos, size = worlds.model_fields(info["layout"], model.geom_pos, model.geom_size,
                                            self._slots)
            model = model.replace(geom_pos=pos, geom_size=size)
        if "vehicle" in info:
            model = dynamics.model(model, info["vehicle"], self._body)
        return model

    def controller(self, info: dict) -> controller.ControllerParams:
        """The flight controller of one env: `controller_params`, or under dynamics
        randomisation that of its vehicle (uavjax.envs.dynamics.controller)."""
        if "vehicle" not in info:
            return self._ctrl
        return dynamics.controller(self._ctrl, info["vehicle"])

    def _wind_sigma(self, info: dict):
        sigma = self.config.wind_sigma
        return sigma * info["vehicle"]["wind_sigma_scale"] if "vehicle" in info else sigma

    # Vehicle state ------------------------------------------------------------------------
    def position(self, data: mjx.Data) -> jnp.ndarray:
        return data.qpos[self._qadr:self._qadr + 3]

    def quaternion(self, data: mjx.Data) -> jnp.ndarray:
        return data.qpos[self._qadr + 3:self._qadr + 7]

    def pose(self, data: mjx.Data) -> jnp.ndarray:
        """Position and heading (x, y, z, yaw): what the target entries of an observation
        depend on besides the target."""
        return jnp.concatenate([self.position(data),
                                controller.yaw_of(self.quaternion(data))[None]])

    def velocity(self, data: mjx.Data) -> jnp.ndarray:
        """World-frame linear velocity."""
        return data.qvel[self._dadr:self._dadr + 3]

    def scan(self, data: mjx.Data, num_beams: int | None = None,
             model: mjx.Model | None = None) -> jnp.ndarray:
        """Lidar ranges; `num_beams=1080` gives BUG2's full scan over the same field of view.
        `model`: the env's own (`self.model(state.info)`; needed in a random world)."""
        beams = self._beams if num_beams is None else lidar.beam_directions(
            num_beams, self.config.lidar_fov_deg)
        return lidar.scan(self._mjx_model if model is None else model, data, self._site,
                          self._body, beams, self.config.max_range)

    # Reset --------------------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        cfg = self.config
        info = {}
        if self._randomised:  # (its own stream: the wind and targets as without it)
            info["vehicle"] = dynamics.draw(rng, cfg)
        rng, k_start, k_target, k_wind = jax.random.split(rng, 4)
        layout = None
        if self._random:  # the world first: the start and the targets keep clear of it
            rng, k_world = jax.random.split(rng)
            world = jax.random.randint(k_world, (), 0, worlds.HELD_OUT, jnp.int32)
            world = world + (worlds.HELD_OUT if cfg.held_out_worlds else 0)
            fixed = None if cfg.random_start else jnp.asarray(cfg.start[:2], jnp.float32)
            layout = worlds.sample(world, cfg.num_pillars, cfg.pillar_radius, cfg.num_boxes,
                                   cfg.box_half_size, fixed, OBSTACLE_CLEARANCE)
            if cfg.riser_worlds > 0 and not cfg.held_out_worlds:
                rng, k_mix = jax.random.split(rng)
                risers = jax.random.uniform(k_mix) < cfg.riser_worlds
                layout = jax.tree.map(lambda a, b: jnp.where(risers, a, b),
                                      worlds.risers(), layout)
            info["layout"] = layout
        start, yaw = self._sample_start(k_start, layout)
        if cfg.task == "nav":
            target = self._sample_target(k_target, start, layout)
        else:
            target = self._waypoints[0]
        quat = jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
        qpos = self._data0.qpos.at[self._qadr:self._qadr + 3].set(start)
        qpos = qpos.at[self._qadr + 3:self._qadr + 7].set(quat)
        model = self.model(info)
        data0 = self._data0.replace(qpos=qpos)
        if "rotor_tau" in self._on:  # the rotors start at hover thrust
            data0 = data0.replace(ctrl=dynamics.hover_ctrl(self.controller(info)))
        data = _mjx_kinematics(model, data0)
        w = (wind.initial(k_wind, cfg.wind_theta, self._wind_sigma(info), cfg.wind_max)
             if cfg.wind else jnp.zeros(3))
        prev_action = jnp.zeros(3)
        if "latency" in self._on:  # the set-point flown before the first command: hover
            info["setpoint"] = jnp.concatenate([jnp.zeros(3), jnp.stack([yaw, 0.0])])
        ranges = self.scan(data, model=model)
        if self._faulty:
            k_fault = faults.key(rng)
            stuck = ranges[cfg.stuck_beam] if cfg.stuck_beam is not None else jnp.zeros(())
            info["stuck_range"] = stuck
            obs = self._observe(data, ranges, target, prev_action, k_fault, stuck)
        else:
            obs = self._observe(data, ranges, target, prev_action)
        zero = jnp.zeros(())
        metrics = {
            "reward/arrival": zero, "reward/collision": zero, "success": zero,
            "collision": zero, "arrivals": zero, "distance": jnp.linalg.norm(target - start),
            "nonfinite": zero,
        }
        info.update(target=target, waypoint=jnp.zeros((), jnp.int32), wind=w,
                    prev_action=prev_action, rng=rng)
        return State(data, obs, zero, zero, metrics, info)

    def _sample_start(self, rng: jax.Array, layout=None) -> tuple[jnp.ndarray, jnp.ndarray]:
        cfg = self.config
        if not cfg.random_start:
            return jnp.asarray(cfg.start, jnp.float32), jnp.asarray(cfg.start_yaw, jnp.float32)
        k_pos, k_yaw = jax.random.split(rng)
        # Away from obstacles and walls, at a safe altitude.
        start = self._rejection_sample(k_pos, cfg.target_xy_range - 0.5, (1.5, 3.5), None,
                                       layout)
        return start, jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)

    def _sample_target(self, rng: jax.Array, start: jnp.ndarray, layout=None) -> jnp.ndarray:
        cfg = self.config
        blocked = None
        if cfg.blocked_targets > 0:  # (its own key: without it, the paper's numbers as before)
            rng, k_blocked = jax.random.split(rng)
            blocked = jax.random.uniform(k_blocked) < cfg.blocked_targets
        return self._rejection_sample(rng, cfg.target_xy_range, cfg.target_z_range, start,
                                      layout, blocked)

    def _rejection_sample(self, rng, xy_range, z_range, start, layout=None,
                          blocked=None) -> jnp.ndarray:
        """A uniform point off the risers' squares (in a random world: at least
        OBSTACLE_CLEARANCE from every obstacle) and at least START_CLEARANCE from start;
        where `blocked` (a traced bool) is true, one of those whose straight x-y line from
        start is blocked (`is_blocked`) if any of the candidates is."""
        k_xy, k_z = jax.random.split(rng)
        xy = jax.random.uniform(k_xy, (_CANDIDATES, 2), minval=-xy_range, maxval=xy_range)
        z = jax.random.uniform(k_z, (_CANDIDATES, 1), minval=z_range[0], maxval=z_range[1])
        points = jnp.concatenate([xy, z], axis=1)
        if layout is None:
            centres = jnp.asarray(RISER_CENTRES, jnp.float32)
            near = jnp.all(jnp.abs(xy[:, None, :] - centres[None]) < RISER_CLEARANCE,
                           axis=-1)
            ok = ~jnp.any(near, axis=1)
        else:
            ok = worlds.clearance(layout, xy) > OBSTACLE_CLEARANCE
        if start is not None:
            ok &= jnp.linalg.norm(points - start, axis=1) >= START_CLEARANCE
        if blocked is not None:
            hard = ok & self.is_blocked(start, points, layout)
            ok = jnp.where(blocked & jnp.any(hard), hard, ok)
        return points[jnp.argmax(ok)]

    def is_blocked(self, start: jnp.ndarray, targets: jnp.ndarray, layout=None) -> jnp.ndarray:
        """Whether the straight x-y line from `start` to each of `targets` (..., 3) passes
        within collision_range of an obstacle's surface (scenario 2: the risers), i.e. a
        straight flight would end in a collision: (...,) bool."""
        layout = worlds.risers() if layout is None else layout
        f = jnp.linspace(0.0, 1.0, _SEGMENT_POINTS)[:, None]
        line = start[:2] + f * (targets[..., None, :2] - start[:2])  # (..., P, 2)
        return jnp.min(worlds.clearance(layout, line), axis=-1) < self.config.collision_range

    # Step ---------------------------------------------------------------------------------
    def command(self, action: jnp.ndarray) -> jnp.ndarray:
        """Network action in [-1, 1]^3 -> (forward speed, climb rate, yaw change)."""
        cfg = self.config
        a = jnp.clip(action, -1.0, 1.0)
        return jnp.array([(a[0] + 1) / 2 * cfg.max_speed, a[1] * cfg.max_climb,
                          a[2] * cfg.max_dyaw])

    def setpoint(self, data: mjx.Data, cmd: jnp.ndarray) -> tuple[jnp.ndarray, ...]:
        """Command -> (world velocity set-point, start yaw, yaw rate) for the next period.

        The yaw set-point ramps from the current yaw psi to psi + dpsi over the period, with
        the matching yaw-rate feed-forward, so a held dpsi turns the vehicle dpsi per period.
        """
        yaw = controller.yaw_of(self.quaternion(data))
        heading = yaw + cmd[2]
        vel_sp = jnp.array([cmd[0] * jnp.cos(heading), cmd[0] * jnp.sin(heading), cmd[1]])
        return vel_sp, yaw, cmd[2] / self.config.ctrl_dt

    def physics(
        self,
        data: mjx.Data,
        vel_sp: jnp.ndarray,
        yaw_sp: jnp.ndarray,
        yaw_rate: jnp.ndarray,
        air: jnp.ndarray,
        model: mjx.Model | None = None,
        info: dict | None = None,
    ) -> mjx.Data:
        """One control period: `substeps` of controller + drag + `mjx.step`.

        The yaw set-point at physics step k (1-based) is yaw_sp + k dt yaw_rate; `air` is
        the wind velocity, constant over the period; `model` the env's (`self.model`);
        `info` the env's state info, which carries its vehicle under dynamics
        randomisation (uavjax.envs.dynamics: its controller, drag, rotor lag and latency,
        with the set-point it flew last) and the key of the velocity estimate's noise.
        """
        cfg, body = self.config, self._body
        info = {} if info is None else info
        p = self.controller(info)
        model = self._mjx_model if model is None else model
        vehicle = info.get("vehicle")
        drag_coeff = cfg.wind_drag * (1.0 if vehicle is None else vehicle["drag_scale"])
        steps = jnp.arange(1, cfg.substeps + 1, dtype=jnp.int32)
        times = cfg.physics_dt * steps.astype(jnp.float32)
        noise, noisy = cfg.velocity_noise_std, "velocity_noise_std" in self._on
        keys = (jax.random.split(jax.random.fold_in(faults.key(info["rng"]), 1), cfg.substeps)
                if noisy else steps)
        delayed, lagged = "latency" in self._on, "rotor_tau" in self._on

        def substep(d: mjx.Data, xs) -> tuple[mjx.Data, None]:
            step, t, key = xs
            vel = self.velocity(d)
            ang_vel = d.qvel[self._dadr + 3:self._dadr + 6]
            if delayed:
                v_sp, y_sp, y_rate = dynamics.setpoints(
                    (vel_sp, yaw_sp, yaw_rate), info["setpoint"], vehicle["latency"], step,
                    cfg.physics_dt)
            else:
                v_sp, y_sp, y_rate = vel_sp, yaw_sp + yaw_rate * t, yaw_rate
            sensed = vel + noise * jax.random.normal(key, (3,)) if noisy else vel
            ctrl = controller.rotor_thrusts(p, self.quaternion(d), sensed, ang_vel, v_sp,
                                            y_sp, y_rate)
            if lagged:
                ctrl = dynamics.lag(d.ctrl, ctrl, vehicle["rotor_tau"], cfg.physics_dt)
            drag = wind.drag_force(air, vel, drag_coeff)
            xfrc = d.xfrc_applied.at[body, :3].set(drag)
            return _mjx_step(model, d.replace(ctrl=ctrl, xfrc_applied=xfrc)), None

        data, _ = jax.lax.scan(substep, data, (steps, times, keys))
        return data

    def step(self, state: State, action: jax.Array) -> State:
        cfg, info = self.config, state.info
        cmd = self.command(action)
        data = state.pipeline_state
        model = self.model(info)
        setpoint = self.setpoint(data, cmd)
        data = self.physics(data, *setpoint, info["wind"], model, info)
        if "latency" in self._on:
            info = {**info, "setpoint": dynamics.carried(
                setpoint, info["vehicle"]["latency"], cfg.ctrl_dt, cfg.physics_dt)}

        chained = cfg.task == "nav" and self._num_targets > 1
        if chained:
            rng, k_wind, k_target = jax.random.split(info["rng"], 3)
        else:
            rng, k_wind = jax.random.split(info["rng"])
        air = info["wind"]
        if cfg.wind:
            air = wind.ou_step(air, k_wind, cfg.ctrl_dt, cfg.wind_theta,
                               self._wind_sigma(info), cfg.wind_max)

        ranges = self.scan(data, model=model)
        pos = self.position(data)
        dist = jnp.linalg.norm(info["target"] - pos)
        collided = ((jnp.min(ranges) < cfg.collision_range) | (pos[2] < cfg.min_altitude)
                    | (pos[2] > cfg.max_altitude))
        arrived = (dist < cfg.arrival_radius) & ~collided
        waypoint = info["waypoint"] + arrived.astype(jnp.int32)
        completed = waypoint >= self._num_targets
        if chained:  # the next target, issued on arrival
            fresh = self._sample_target(k_target, pos, info.get("layout"))
            target = jnp.where(arrived & ~completed, fresh, info["target"])
        elif cfg.task == "nav":
            target = info["target"]
        else:
            target = self._waypoints[jnp.minimum(waypoint, self._num_targets - 1)]

        f32 = lambda x: jnp.asarray(x).astype(jnp.float32)  # noqa: E731
        r_arrival = f32(jnp.where(arrived, cfg.arrival_reward, 0.0))
        r_collision = f32(jnp.where(collided, cfg.collision_reward, 0.0))
        if self._faulty:
            k_fault = faults.key(info["rng"])
            obs = self._observe(data, ranges, target, cmd, k_fault, info["stuck_range"])
        else:
            obs = self._observe(data, ranges, target, cmd)
        nonfinite = ~jnp.all(jnp.isfinite(obs))
        obs = jnp.where(nonfinite, 0.0, obs)  # reported in metrics, ends the episode
        done = collided | completed | nonfinite
        metrics = {
            **state.metrics,  # wrappers may keep entries of their own here
            "reward/arrival": r_arrival, "reward/collision": r_collision,
            "success": f32(completed), "collision": f32(collided), "arrivals": f32(arrived),
            "distance": dist, "nonfinite": f32(nonfinite),
        }
        info = {**info, "target": target, "waypoint": waypoint, "wind": air,
                "prev_action": cmd, "rng": rng}
        reward = r_arrival + r_collision
        return state.replace(pipeline_state=data, obs=obs, reward=reward,
                             done=f32(done), metrics=metrics, info=info)

    def _observe(self, data, ranges, target, prev_action, fault_key=None,
                 stuck=None) -> jnp.ndarray:
        """The observation (uavjax.envs.observation): ranges, previous command, heading,
        elevation and distance to the target; with a `fault_key`, as the faulty sensors
        report them (uavjax.envs.faults)."""
        pose = self.pose(data)
        rel = target - pose[:3]
        if fault_key is not None:
            ranges, rel = faults.sense(fault_key, ranges, rel, stuck, self.config,
                                       on=self._on)
        return jnp.concatenate([ranges, prev_action, target_features(rel, pose[3])])


