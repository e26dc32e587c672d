"""Sensor faults (uavjax.envs.faults): their statistics over many draws, and that they
change the observation only: the physics, collisions and rewards stay the nominal env's."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import jitted
from test_cli import one_line_exit_2

import uavjax.envs as envs
from uavjax.envs import dynamics, faults, variation
from uavjax.errors import UsageError

NOMINAL = envs.EnvConfig()
DRAWS = 4000


def sensed(key_seed=0, ranges=5.0, **fields):
    """`DRAWS` draws of faults.sense on 20 beams reading `ranges` and a target 3 m ahead."""
    cfg = dataclasses.replace(NOMINAL, **fields)
    keys = jax.random.split(jax.random.key(key_seed), DRAWS)
    r = jnp.full((cfg.num_beams,), ranges, jnp.float32)
    rel = jnp.array([3.0, 0.0, 0.0])
    out, target = jax.vmap(lambda k: faults.sense(k, r, rel, jnp.float32(7.0), cfg))(keys)
    return np.asarray(out), np.asarray(target)


def test_range_noise_and_bias_statistics():
    out, target = sensed(lidar_noise_std=0.05, lidar_bias=0.1)
    assert abs(out.mean() - 5.1) < 0.002 and abs(out.std() - 0.05) < 0.002
    np.testing.assert_array_equal(target, np.tile([3.0, 0.0, 0.0], (DRAWS, 1)))
    near, _ = sensed(ranges=0.0, lidar_noise_std=0.5)  # clipped into [0, max_range]
    far, _ = sensed(ranges=10.0, lidar_noise_std=0.5)
    assert near.min() == 0.0 and far.max() == 10.0 and (near == 0).mean() > 0.4


@pytest.mark.parametrize("reads, value", [("max", 10.0), ("zero", 0.0)])
def test_dropout_rate_and_reading(reads, value):
    out, _ = sensed(beam_dropout=0.1, dropout_reads=reads)
    dropped = out == value
    assert np.all(dropped | (out == 5.0))
    assert abs(dropped.mean() - 0.1) < 0.005  # 80 000 beam draws: std 0.001
    per_beam = dropped.mean(axis=0)  # independent per beam
    assert per_beam.min() > 0.08 and per_beam.max() < 0.12


def test_stuck_beam_and_target_noise():
    out, target = sensed(stuck_beam=3, target_noise_std=0.2, lidar_noise_std=0.01)
    np.testing.assert_array_equal(out[:, 3], 7.0)  # the frozen reading, never noised
    assert abs(out[:, 4].std() - 0.01) < 0.001
    assert np.all(np.abs(target.mean(axis=0) - [3.0, 0.0, 0.0]) < 0.02)
    np.testing.assert_allclose(target.std(axis=0), 0.2, atol=0.01)


def test_what_fixes_a_program_is_which_faults_and_ranges_are_on_not_their_values():
    """variation.structure: two envs that set the same faults and ranges on, at other values,
    share their compiled programs; one more on, or another dropout reading, does not; the
    values come as arrays of fixed shapes, and `replace` puts them back in a config."""
    a = envs.make_config(beam_dropout=0.3, mass_scale=(1.2, 1.2), latency=(0, 4))
    b = envs.make_config(beam_dropout=0.1, mass_scale=(0.8, 1.3), latency=(2, 2))
    assert variation.on(a) == {"beam_dropout", "mass_scale", "latency"}
    assert variation.structure(a) == variation.structure(b)
    others = [dataclasses.replace(b, **f) for f in ({"lidar_bias": 0.1}, {"dropout_reads":
              "zero"}, {"mass_scale": (1.0, 1.0)})]
    for other in others + [NOMINAL]:
        assert variation.structure(other) != variation.structure(a)
    assert variation.on(NOMINAL) == set() and not dynamics.active(NOMINAL)
    va, vb = variation.values(a), variation.values(b)
    assert [(va[k].shape, va[k].dtype) for k in va] == [(vb[k].shape, vb[k].dtype) for k in vb]
    assert vb["latency"].dtype == np.int32
    np.testing.assert_array_equal(vb["mass_scale"], np.float32([0.8, 1.3]))
    back = variation.replace(a, vb)
    assert back.beam_dropout == vb["beam_dropout"] and a.beam_dropout == 0.3  # a copy
    drawn = [dynamics.draw(jax.random.key(k), back) for k in range(20)]  # b's ranges
    mass, late = (np.array([d[n] for d in drawn]) for n in ("mass_scale", "latency"))
    assert 0.8 <= mass.min() < mass.max() <= 1.3 and set(late.tolist()) == {2}


FAULTY = dict(lidar_noise_std=0.05, beam_dropout=0.1, stuck_beam=0, target_noise_std=0.1)


@pytest.mark.slow  # compiles a flight; the reference is the next test's jitted env
def test_one_flight_flies_every_value_of_its_faults():
    """A flight compiled for one env flies another of its structure (variation.values)
    as that env's own reset and step do, and not as the env it was compiled for."""
    from uavjax import evaluation

    a = envs.make(scenario=2, task="nav", wind=True, **FAULTY | dict(
        lidar_noise_std=0.3, beam_dropout=0.4, target_noise_std=0.5))
    b = jitted(2, "nav", True, **FAULTY)
    w = jax.random.normal(jax.random.key(1), (a.observation_size, 3)) * 0.3
    act = jax.jit(lambda params, state, carry: (jnp.tanh(state.obs @ w), carry))
    init = lambda shape: jnp.zeros(shape)  # noqa: E731
    steps, key = 12, jax.random.key(3)
    flight = evaluation.Flight(a, 4, max_steps=steps, record=True)
    got = flight.fly(act, init, None, key, variation.values(b.env.config)).path
    own = flight.fly(act, init, None, key).path
    position = jax.vmap(b.env.position)
    state = jax.vmap(b.reset)(jax.random.split(key, 4))
    want = [position(state.pipeline_state)]
    for _ in range(steps):
        state = jax.vmap(b.step)(state, act(None, state, None)[0])
        want.append(position(state.pipeline_state))
    live = ~np.isnan(np.asarray(got[:, :, 0]))
    np.testing.assert_allclose(np.asarray(got)[live], np.asarray(jnp.stack(want))[live],
                               atol=1e-5)
    assert live[-1].any() and np.abs(np.asarray(own - got))[live].max() > 1e-3
    with pytest.raises(ValueError, match="cannot fly one with"):  # another structure
        flight.fly(act, init, None, key, variation.values(NOMINAL))


@pytest.mark.slow  # compiles an env of its own
def test_faults_change_the_observation_only(windy2):
    """Same actions, same seed: the faulty env's physics, wind, rewards and dones are the
    nominal's to the bit; its observations differ, per env and per reset, reproducibly."""
    nominal, faulty = windy2, jitted(2, "nav", True, **FAULTY)
    keys = jax.random.split(jax.random.key(3), 4)
    a, b = jax.vmap(nominal.reset)(keys), jax.vmap(faulty.reset)(keys)
    again = jax.vmap(faulty.reset)(keys)
    np.testing.assert_array_equal(a.pipeline_state.qpos, b.pipeline_state.qpos)
    np.testing.assert_array_equal(b.obs, again.obs)  # reproducible from the seed
    assert not np.array_equal(a.obs[:, :20], b.obs[:, :20])
    assert not np.array_equal(b.obs[0, 1:20], b.obs[1, 1:20])  # drawn per env
    stuck = b.obs[:, 0]
    actions = jnp.tile(jnp.array([0.5, 0.2, -0.3]), (4, 1))
    for _ in range(3):
        a, b = jax.vmap(nominal.step)(a, actions), jax.vmap(faulty.step)(b, actions)
        np.testing.assert_array_equal(a.pipeline_state.qpos, b.pipeline_state.qpos)
        np.testing.assert_array_equal(a.info["wind"], b.info["wind"])
        np.testing.assert_array_equal(a.reward, b.reward)
        np.testing.assert_array_equal(a.done, b.done)
        np.testing.assert_array_equal(b.obs[:, 0], stuck)  # frozen for the episode
        np.testing.assert_array_equal(a.obs[:, 20:23], b.obs[:, 20:23])  # the command
        assert not np.array_equal(a.obs[:, 23:], b.obs[:, 23:])  # the noisy target


@pytest.mark.parametrize("fields, message", [
    ({"lidar_noise_std": -0.1}, "lidar_noise_std must be a non-negative"),
    ({"lidar_bias": 12.0}, "lidar_bias must be a number of magnitude below"),
    ({"beam_dropout": 1.5}, "beam_dropout must be a probability"),
    ({"dropout_reads": "nan"}, "unknown dropout_reads"),
    ({"stuck_beam": 20}, "stuck_beam must be a beam index in \\[0, 20\\)"),
    ({"target_noise_std": float("nan")}, "target_noise_std must be a non-negative"),
])
def test_bad_fault_settings_are_one_line(fields, message):
    with pytest.raises(UsageError, match=message):
        envs.EnvConfig(**fields)


def test_bad_fault_options_exit_2_and_four_faults_are_eval_only(tmp_path, capsys):
    """train.py offers the faults a run trains with (--preset randomised's); the others
    (a bias, a stuck beam, what a dropped beam reads, target noise) are eval.py's."""
    import eval as eval_cli
    import train as train_py

    assert "beam_dropout must be a probability" in one_line_exit_2(
        train_py.main, ["--beam-dropout", "2"], capsys)
    for option in ("--stuck-beam", "--lidar-bias", "--target-noise-std", "--dropout-reads"):
        assert f"unrecognized arguments: {option}" in one_line_exit_2(
            train_py.main, [option, "1"], capsys)
    assert "stuck_beam must be a beam index" in one_line_exit_2(
        eval_cli.main, ["--approach", "bug2", "--stuck-beam", "-1", "--out",
                        str(tmp_path / "out")], capsys)


def test_eval_offers_every_fault_and_names_its_files(capsys):
    import eval as eval_cli

    from uavjax.envs import dynamics

    _, offered = eval_cli._parser()
    assert set(faults.FIELDS) <= {n.split(".")[-1] for n in offered}  # every fault
    assert set(dynamics.FIELDS) <= {n.split(".")[-1] for n in offered}  # every vehicle factor
    assert faults.label({"mass_scale": (1.3, 1.3), "latency": (0, 4),
                         "motor_scale": (1.0, 1.0)}) == "-mass_scale1.3-latency0-4"
    assert faults.label({"beam_dropout": 0.1, "stuck_beam": 3, "lidar_bias": 0.0,
                         "dropout_reads": "zero"}) == \
        "-beam_dropout0.1-dropout_reads-zero-stuck_beam3"
    assert faults.label({"dropout_reads": "max", "stuck_beam": None}) == ""
    assert "sensor faults and dynamics ranges go with one evaluation" in one_line_exit_2(
        eval_cli.main, ["--paper", "--lidar-noise-std", "0.05"], capsys)
    assert "--factors goes with --robustness" in one_line_exit_2(
        eval_cli.main, ["--approach", "bug2", "--factors", "beam_dropout"], capsys)
    assert "unknown robustness factor(s) mass" in one_line_exit_2(
        eval_cli.main, ["--robustness", "--factors", "mass", "--out", "/nonexistent/x"],
        capsys)


@pytest.mark.slow  # compiles BUG2 and an actor, each with and without a fault
def test_robustness_sweeps_a_fault_beside_bug2(tmp_path):
    """eval_modes.robustness: every run and BUG2 at each grid point on the same trials, the
    points of a factor on one compiled flight and one compiled BUG2; its nominal point is
    the plain evaluation's figures; a dropout of every beam reading zero (an obstacle on
    every side) makes BUG2 fly otherwise; the files are written."""
    from test_eval import fake_run

    from uavjax import eval_modes, protocol

    run = fake_run(tmp_path / "run", env={"scenario": 2})
    opts = eval_modes.Options(trials=4, out=tmp_path / "rob")
    grid = {"beam_dropout": (0.0, 0.5, 1.0)}
    rows = eval_modes.robustness([run], {"dropout_reads": "zero"}, opts, grid=grid)
    assert [(r["value"], r["approach"]) for r in rows] == [
        (v, a) for v in grid["beam_dropout"] for a in ("3DBUG2", "3DDC-D")]
    env = eval_modes.make_env({"scenario": 2, "dropout_reads": "zero"})
    faulty = [eval_modes.make_env({"scenario": 2, "dropout_reads": "zero", "beam_dropout": v})
              for v in (0.5, 1.0)]
    flights = {protocol._flight_key(e, 4) for e in faulty}
    bug2s = {protocol._actor_key(e, 4, None) for e in faulty}
    for programs in (flights, bug2s):  # the env's and BUG2's: one program for both values
        assert len(programs) == 1 and programs <= protocol._ROLLOUTS.keys()
    plain = protocol.evaluate_all(env, 4, 0, [(None, None), (eval_modes.load(run), run)])
    for row, r in zip(rows[:2], plain):
        assert (row["success"], row["time_all"]) == (r.metrics["success"],
                                                     r.metrics["time_all"])
    assert (rows[0]["success"], rows[0]["time_all"]) != (rows[4]["success"],
                                                         rows[4]["time_all"])
    assert all(0 <= r["success_low"] <= r["success"] <= r["success_high"] <= 1 for r in rows)
    for name in ("robustness.md", "results.json", "robustness.png"):
        assert (tmp_path / "rob" / name).stat().st_size > 0
    with pytest.raises(UsageError, match="already holds results"):  # unless asked
        eval_modes.robustness([run], {}, opts, grid=grid)
