"""Dynamics randomisation (uavjax.envs.dynamics): hand-computed hover thrust and rotor lag,
latency against a hand-built schedule of physics steps, draws per env and per reset, the
nominal env untouched, brax's randomization_fn, and bad ranges as one line."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import jitted
from mujoco import mjx
from test_cli import one_line_exit_2

import uavjax.envs as envs
from uavjax import cli
from uavjax.envs import controller, dynamics, variation, wind, wrappers
from uavjax.errors import UsageError

CALM = jnp.zeros(3)
MASS = 1.93  # mjcf/quadrotor.xml
G = 9.81


def hold(j, state, vel_sp, periods):
    """`periods` control periods of one velocity set-point at the start yaw."""
    # committed to the device, as physics' outputs are: one program for every period
    data, info = jax.device_put((state.data, state.info), jax.devices()[0])
    model = j.env.model(info)
    yaw = controller.yaw_of(j.env.quaternion(data))
    for _ in range(periods):
        data = j.physics(data, jnp.asarray(vel_sp, jnp.float32), yaw, jnp.float32(0.0), CALM,
                         model, info)
    return data, model


def test_a_heavier_vehicle_with_weaker_lagging_motors_hovers_on_more_thrust():
    """1.25 times the mass, 0.8 times the motor constant, a 50 ms rotor lag: the rotors
    start at its hover command, 1.25 m g / (4 x 0.8) each; after 5 s of a hover set-point
    the thrust is 1.25 m g to 0.5 %, drawn by commands 1 / 0.8 times the nominal's, and the
    vehicle has held its altitude."""
    j = jitted(1, "nav", False, mass_scale=(1.25, 1.25), motor_scale=(0.8, 0.8),
               rotor_tau=(0.05, 0.05))
    state = j.reset(jax.random.key(0))
    np.testing.assert_allclose(state.data.ctrl, 1.25 * MASS * G / (4 * 0.8), rtol=1e-5)
    data, model = hold(j, state, [0, 0, 0], 25)
    force = np.asarray(data.actuator_force)  # thrust per unit command, per rotor
    thrust = float(np.sum(np.asarray(model.actuator_gear)[:, 2] * force))
    assert abs(thrust / (1.25 * MASS * G) - 1) < 5e-3
    assert abs(force.sum() / (1.25 * MASS * G / 0.8) - 1) < 5e-3
    assert abs(float(j.env.position(data)[2]) - 2.5) < 0.02
    np.testing.assert_allclose(float(model.body_mass[j.env._body]), 1.25 * MASS, rtol=1e-6)


def test_rotor_lag_is_first_order():
    dt, tau = 0.01, 0.05
    out = dynamics.lag(jnp.zeros(4), jnp.ones(4), jnp.float32(tau), dt)
    np.testing.assert_allclose(out, 1 - np.exp(-dt / tau), rtol=1e-6)
    np.testing.assert_array_equal(dynamics.lag(jnp.zeros(4), jnp.ones(4), 0.0, dt), 1.0)


@pytest.mark.slow
def test_latency_delays_the_set_point_by_exactly_k_physics_steps(calm1):
    """Latency 3: the period flies the previous set-point (hover) for 3 physics steps, then
    the new one with its yaw ramp from then on, as a hand-built sequence of controller +
    drag + mjx.step gives; the next period goes on with the ramp where it was left."""
    k = 3
    late = jitted(1, "nav", False, latency=(k, k))
    s = late.reset(jax.random.key(1))
    nominal = calm1.reset(jax.random.key(1))
    np.testing.assert_array_equal(s.data.qpos, nominal.data.qpos)  # the same start
    env = late.env
    yaw0 = controller.yaw_of(env.quaternion(s.data))
    vel_sp, rate = jnp.array([0.2, 0.0, 0.25]), jnp.float32(0.5)
    new = (vel_sp, yaw0, rate)
    model = env.model(s.info)
    p, dt = env.controller_params, env.config.physics_dt

    @jax.jit
    def physics_step(d, v, y, r):
        u = controller.rotor_thrusts(p, env.quaternion(d), env.velocity(d), d.qvel[3:6], v, y,
                                     r)
        xfrc = d.xfrc_applied.at[env._body, :3].set(wind.drag_force(CALM, env.velocity(d),
                                                                    env.config.wind_drag))
        return mjx.step(model, d.replace(ctrl=u, xfrc_applied=xfrc))

    d = s.data
    for i in range(1, 21):
        if i <= k:  # the previous period's set-point: hover at the start yaw
            d = physics_step(d, jnp.zeros(3), yaw0, jnp.float32(0.0))
        else:
            d = physics_step(d, vel_sp, yaw0 + rate * (i - k) * dt, rate)
    out = late.physics(s.data, *new, CALM, model, s.info)
    np.testing.assert_allclose(out.qpos, d.qpos, atol=1e-5)
    np.testing.assert_allclose(out.qvel, d.qvel, atol=1e-4)
    undelayed = calm1.physics(s.data, *new, CALM)
    assert np.abs(np.asarray(undelayed.qvel - out.qvel)).max() > 1e-3
    carried = dynamics.carried(new, jnp.int32(k), 0.2, dt)
    np.testing.assert_allclose(carried, [0.2, 0.0, 0.25, yaw0 + rate * 0.17, 0.5], rtol=1e-6)
    after = late.step(s, jnp.array([0.0, 1.0, 0.0]))  # the step carries its set-point on
    cmd = env.command(jnp.array([0.0, 1.0, 0.0]))
    expected = dynamics.carried(env.setpoint(s.data, cmd), jnp.int32(k), 0.2, dt)
    np.testing.assert_allclose(after.info["setpoint"], expected, rtol=1e-6)


def test_draws_are_per_env_per_key_within_their_ranges():
    cfg = envs.EnvConfig(mass_scale=(0.7, 1.3), latency=(0, 4), com_offset=0.02,
                         rotor_tau=(0.0, 0.03))
    keys = jax.random.split(jax.random.key(0), 2000)
    d = jax.vmap(lambda k: dynamics.draw(k, cfg))(keys)
    again = jax.vmap(lambda k: dynamics.draw(k, cfg))(keys)
    for name in d:
        np.testing.assert_array_equal(d[name], again[name])  # reproducible from the key
    m = np.asarray(d["mass_scale"])
    assert 0.7 <= m.min() < 0.71 and 1.29 < m.max() <= 1.3 and abs(m.mean() - 1) < 0.02
    assert sorted(set(np.asarray(d["latency"]).tolist())) == [0, 1, 2, 3, 4]
    assert np.abs(np.asarray(d["com_offset"])).max() <= 0.02
    np.testing.assert_array_equal(d["motor_scale"], 1.0)  # a range left off: the nominal
    assert len(np.unique(m)) == 2000  # each env (each reset's key) its own vehicle
    assert dynamics.active(cfg) and not dynamics.active(envs.EnvConfig())
    assert dynamics.ranges(cfg) == {"mass_scale": [0.7, 1.3], "rotor_tau": [0.0, 0.03],
                                    "latency": [0, 4], "com_offset": 0.02}
    assert dynamics.ranges(envs.EnvConfig()) == {}


@pytest.mark.slow  # compiles a windy env of its own
def test_neutral_draws_fly_the_nominal_env_bit_for_bit(windy2):
    """The randomised path with every draw neutral is the nominal env to the bit (the
    draws' own stream leaves the wind and targets alone); a doubled wind sigma doubles the
    first wind draw."""
    env = envs.make(scenario=2, task="nav", wind=True)
    env._randomised = True
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
    keys = jax.random.split(jax.random.key(5), 4)
    a, b = jax.vmap(windy2.reset)(keys), reset(keys)
    assert "vehicle" in b.info and "vehicle" not in a.info
    actions = jnp.tile(jnp.array([0.5, 0.3, -0.2]), (4, 1))
    for _ in range(3):
        np.testing.assert_array_equal(a.pipeline_state.qpos, b.pipeline_state.qpos)
        np.testing.assert_array_equal(a.obs, b.obs)
        np.testing.assert_array_equal(a.info["wind"], b.info["wind"])
        np.testing.assert_array_equal(a.reward, b.reward)
        a, b = jax.vmap(windy2.step)(a, actions), step(b, actions)
    gusty = envs.make(scenario=2, task="nav", wind=True, wind_sigma_scale=(2.0, 2.0),
                      wind_max=10.0)
    # one program for both scales (the scale an input: variation.values); the reset's wind
    # only (XLA leaves out the rest)
    wind_of = jax.jit(jax.vmap(lambda values, key: gusty.varied(values).reset(key).info["wind"],
                               (None, 0)))
    doubled = dataclasses.replace(gusty.config, wind_sigma_scale=(4.0, 4.0))
    np.testing.assert_allclose(wind_of(variation.values(doubled), keys),
                               2 * wind_of(variation.values(gusty.config), keys), rtol=1e-6)


@pytest.mark.slow  # compiles two wrapped envs
def test_each_reset_draws_a_vehicle_and_brax_randomization_fn_gives_each_env_a_model():
    env = envs.make(scenario=1, task="nav", wind=False, mass_scale=(0.8, 1.2),
                    velocity_noise_std=0.05)
    wrapped = wrappers.wrap_for_training(env, episode_length=2)
    reset, step = jax.jit(wrapped.reset), jax.jit(wrapped.step)
    s = reset(jax.random.split(jax.random.PRNGKey(0), 8))
    first = np.asarray(s.info["vehicle"]["mass_scale"])
    assert len(np.unique(first)) == 8
    hover = jnp.tile(jnp.array([-1.0, 0.0, 0.0]), (8, 1))
    s = step(s, hover)
    np.testing.assert_array_equal(s.info["vehicle"]["mass_scale"], first)  # per episode
    s = step(s, hover)  # the time limit: every env resets with a vehicle of its own
    second = np.asarray(s.info["vehicle"]["mass_scale"])
    assert not np.any(second == first) and np.all((0.8 <= second) & (second <= 1.2))

    nominal = envs.make(scenario=1, task="nav", wind=False)

    def randomization_fn(model):  # brax's contract: the batched model and its in_axes
        mass = jnp.stack([model.body_mass, model.body_mass.at[nominal._body].multiply(1.5)])
        in_axes = jax.tree.map(lambda _: None, model).tree_replace({"body_mass": 0})
        return model.tree_replace({"body_mass": mass}), in_axes

    dr = wrappers.wrap_for_training(nominal, randomization_fn=randomization_fn)
    s = jax.jit(dr.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
    step = jax.jit(dr.step)
    for _ in range(5):  # the nominal controller under the heavier model sinks
        s = step(s, jnp.tile(jnp.array([-1.0, 0.0, 0.0]), (2, 1)))
    z = np.asarray(s.pipeline_state.qpos[:, 2])
    assert abs(z[0] - 2.5) < 0.02 and z[1] < 2.3
    assert nominal.mjx_model.body_mass.shape == (nominal.mj_model.nbody,)  # left nominal


@pytest.mark.parametrize("fields, message", [
    ({"mass_scale": (-0.5, 1.0)}, "mass_scale must be a range of scales 0 < lo <= hi"),
    ({"motor_scale": (1.0, 0.8)}, "motor_scale must be a range of scales 0 < lo <= hi"),
    ({"latency": (-1, 2)}, "latency must be whole physics steps 0 <= lo <= hi <= 20"),
    ({"latency": (0, 21)}, "latency must be whole physics steps"),
    ({"latency": (0.5, 1)}, "latency must be whole physics steps"),
    ({"rotor_tau": (0.1, 0.05)}, "rotor_tau must be a range 0 <= lo <= hi <= 1"),
    ({"drag_scale": (1.0,)}, "drag_scale must be a range of two numbers"),
    ({"com_offset": 0.5}, "com_offset must be at most 0.1 m"),
    ({"velocity_noise_std": -1.0}, "velocity_noise_std must be a non-negative"),
])
def test_bad_ranges_are_one_line(fields, message):
    with pytest.raises(UsageError, match=message):
        dataclasses.replace(envs.EnvConfig(), **fields)


def test_bad_range_options_exit_2(capsys):
    import train as train_py

    assert "mass_scale must be a range of scales" in one_line_exit_2(
        train_py.main, ["--mass-scale", "1.2", "0.8"], capsys)
    assert "latency must be whole physics steps" in one_line_exit_2(
        train_py.main, ["--latency", "-1", "0"], capsys)
    assert "expected an integer, got '0.5'" in one_line_exit_2(
        train_py.main, ["--latency", "0.5", "1"], capsys)
    parser, names = train_py._parser()
    given = cli.given_options(parser.parse_args(["--latency", "0", "4", "--num-pillars", "2",
                                                 "5", "--mass-scale", "0.7", "1.3"]), names)
    assert given == {"env.latency": (0, 4), "env.num_pillars": (2, 5),
                     "env.mass_scale": (0.7, 1.3)}
    assert all(isinstance(v, int) for v in given["env.latency"])


def test_the_randomised_preset_and_the_robustness_grid_points():
    from uavjax import eval_modes
    from uavjax.agents.config import approach_config

    cfg = approach_config("3DDC-D", preset_name="randomised", env={"scenario": 1})
    assert cfg.env.scenario == 1 and cfg.env.mass_scale == (0.7, 1.3)  # both kept
    assert cfg.schedule == approach_config("3DDC-D").schedule  # the approach's own
    assert cfg.env.beam_dropout == 0.1 and dynamics.active(cfg.env)
    assert eval_modes.setting("latency", 4) == {"latency": (4, 4)}
    assert eval_modes.setting("mass_scale", 1.3) == {"mass_scale": (1.3, 1.3)}
    assert eval_modes.setting("combined", 0.5) == {
        "mass_scale": (1.15, 1.15), "motor_scale": (0.9, 0.9), "lidar_noise_std": 0.025,
        "beam_dropout": 0.05, "latency": (2, 2)}
    assert eval_modes.setting("combined", 0.0) == {
        "mass_scale": (1.0, 1.0), "motor_scale": (1.0, 1.0), "lidar_noise_std": 0.0,
        "beam_dropout": 0.0, "latency": (0, 0)}  # the nominal env
    for factor, values in eval_modes.ROBUSTNESS.items():  # every point a valid env
        for v in values:
            dataclasses.replace(envs.EnvConfig(), **eval_modes.setting(factor, v))
