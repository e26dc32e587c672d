"""Training and evaluation split over devices (uavjax.sharding): on two forced CPU devices
(a subprocess with XLA_FLAGS=--xla_force_host_platform_device_count=2, since the device
count is fixed when JAX starts), the same chunks and evaluation split over two devices end
where the single-device run ends, by env and by seed (the real env's state splits as the
stub's); runs move between one device and two (trained on either, read, resumed and
fine-tuned on the other); impossible splits are one line."""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import sharded_run
import train as train_py
import uavjax
import uavjax.envs as envs
from stub_env import TINY, StubEnv
from uavjax import checkpoint, export, protocol, training

TESTS = Path(__file__).parent


def run_two_devices(root) -> dict:
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"
    env = {**os.environ, "XLA_FLAGS": flags.strip(),
           "PYTHONPATH": os.pathsep.join([str(TESTS), str(TESTS.parent)])}
    proc = subprocess.run([sys.executable, str(TESTS / "sharded_run.py"), str(root)], env=env,
                          cwd=TESTS, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def check(r: dict, axis: int, shard_shape: list[int], rtol: float) -> None:
    assert r["split_axis"] == axis and r["env_state_devices"] == [2]
    assert r["obs_shard_shape"] == shard_shape  # each device holds half the batch
    assert r["sharded_after"] == 2  # and still does after the chunks (no gather to one)
    assert r["init"] == 0.0 and r["learned"] > 0  # the chunks ran updates
    # float32 rounding only: a split sum adds its parts in another order
    assert r["params"] <= rtol * r["params_scale"] and r["obs"] <= 1e-4
    assert r["done_equal"]
    assert r["eval_success_equal"] and r["eval_return"] <= 1e-3  # the evaluation split too


@pytest.fixture(scope="module")
def two_devices(tmp_path_factory) -> dict:
    """The stub's and the real env's runs split over two devices in one subprocess, each
    against its single-device reference run here; and the runs moved between one and two
    devices; `root` holds the runs (ref: a run trained here; one-half: trained here on one
    device, then resumed there on two; two: half a run trained there on two)."""
    root, env = tmp_path_factory.mktemp("runs"), StubEnv(TINY.env)
    training.train(dataclasses.replace(TINY, total_steps=TINY.total_steps // 2),
                   root / "one-half", progress=False, env=env, devices=1)
    out = run_two_devices(root)
    for k in sharded_run.STUB:
        out["stub"][k] = sharded_run.compare(env, TINY, out["stub"][k], root / f"stub-{k}.npz")
    cfg = sharded_run.real_config()
    out["real"] = sharded_run.compare(envs.UAVNavEnv(cfg.env), cfg, out["real"],
                                      root / "real.npz")
    training.train(TINY, root / "ref", progress=False, env=env, devices=1)
    out["port"]["ref"] = sharded_run.rows(root / "ref")
    return out | {"root": root}


@pytest.mark.slow
def test_sharded_equals_single_device_in_the_stub(two_devices):
    r = two_devices["stub"]
    check(r["envs"], axis=1, shard_shape=[1, 4, 10], rtol=1e-5)  # one seed, its envs split
    check(r["seeds"], axis=0, shard_shape=[1, 8, 10], rtol=1e-5)  # a seed per device
    assert "cannot split 3 seed(s) x 9 envs over 2 devices" in two_devices["refused"]
    t = two_devices["port"]  # train() split over two devices, stopped halfway and resumed
    assert [r["step"] for r in t["ref"]] == ["0", "256", "512"]
    assert t["two"] == t["ref"]


@pytest.mark.slow
def test_the_real_envs_state_splits_as_the_stubs(two_devices):
    """The real env's state (MJX's data, the wind, the targets) placed on the two devices,
    its envs split, is the single-device one; the chunks that step it are the stub's."""
    r = two_devices["real"]
    assert r["split_axis"] == 1 and r["env_state_devices"] == [2]
    assert r["obs_shard_shape"] == [1, 8, 26] and r["init"] == 0.0


@pytest.mark.slow
def test_a_run_of_one_device_resumes_on_two_and_a_run_of_two_reads_on_one(two_devices,
                                                                        tmp_path):
    """1 -> 2: a one-device run resumed on two devices ends where the one-device run ends,
    and its policy reads there. 2 -> 1: half a run trained on two devices reads here in
    load_policy, flies the protocol's trials, exports to ONNX, resumes on one device to
    the end of the one-device run, and starts a fine-tuned run."""
    t, root = two_devices["port"], two_devices["root"]
    assert t["one_half"] == t["ref"]
    here = uavjax.load_policy(root / "one-half", step=TINY.total_steps // 2)
    obs = np.full((1, here.obs_size), 0.5, np.float32)
    np.testing.assert_allclose(here(obs)[0], t["one_half_action"], atol=1e-6)

    two = root / "two"
    policy = uavjax.load_policy(two)
    assert policy.step == TINY.total_steps // 2
    result = protocol.evaluate(StubEnv(TINY.env), 8, 0, policy, two)
    assert result.checkpoint_step == policy.step and result.trials == 8
    assert export.main([str(two), "--out", str(tmp_path / "p.onnx")]) == 0
    training.train(TINY, two, resume=True, progress=False, env=StubEnv(TINY.env), devices=1)
    assert sharded_run.rows(two) == t["ref"]
    tuned = dataclasses.replace(TINY, init_from=str(two), total_steps=16 * 8)
    training.train(tuned, tmp_path / "tuned", progress=False, env=StubEnv(TINY.env),
                   devices=1)
    assert checkpoint.latest_step(tmp_path / "tuned") == 16 * 8


@pytest.mark.slow
def test_a_checkpoint_of_device_arrays_split_over_two_devices_reads_on_one(two_devices):
    """checkpoint.save writes host arrays; a checkpoint of device arrays (as uavjax wrote
    them before 2026-12-25) split over two devices restores here on one, state and policy,
    to the single-device initial state."""
    assert two_devices["port"]["device_arrays"] == [2]
    run = two_devices["root"] / "device-arrays"
    trainer = training.shared_trainer(TINY, StubEnv(TINY.env), devices=1)
    want = training.seed_state(trainer.init([0]), 0)
    step, got = checkpoint.restore_state(run, want)
    assert step == 0
    for x, y in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
        np.testing.assert_array_equal(x, y)
    actor = checkpoint.restore_policy(run, want.params.actor)
    for x, y in zip(jax.tree.leaves(actor), jax.tree.leaves(want.params.actor)):
        np.testing.assert_array_equal(x, y)


def test_more_devices_than_the_machine_has_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train_py.main(["--devices", "64", "--run-dir", str(tmp_path / "r")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--devices must be in 1.." in err[0], err
    assert not (tmp_path / "r").exists()
