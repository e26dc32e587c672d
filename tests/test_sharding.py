"""Training and evaluation split over devices (uavjax.sharding): on two forced CPU devices
(a subprocess with XLA_FLAGS=--xla_force_host_platform_device_count=2, since the device
count is fixed when JAX starts), the same chunks and evaluation split over two devices end
where the single-device run ends, by env and by seed; impossible splits are one line."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import train as train_py

TESTS = Path(__file__).parent


def run_two_devices(*args) -> dict:
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"
    env = {**os.environ, "XLA_FLAGS": flags.strip(),
           "PYTHONPATH": os.pathsep.join([str(TESTS), str(TESTS.parent)])}
    proc = subprocess.run([sys.executable, str(TESTS / "sharded_run.py"), *args], env=env,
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
    if "eval_return" in r:  # the evaluation split over the devices too
        assert r["eval_success_equal"] and r["eval_return"] <= 1e-3


@pytest.fixture(scope="module")
def two_devices() -> dict:
    """The stub's and the real env's comparisons, from one subprocess."""
    return run_two_devices("stub", "real")


@pytest.mark.slow
def test_sharded_equals_single_device_in_the_stub(two_devices):
    r = two_devices["stub"]
    check(r["envs"], axis=1, shard_shape=[1, 4, 10], rtol=1e-5)  # one seed, its envs split
    check(r["seeds"], axis=0, shard_shape=[1, 8, 10], rtol=1e-5)  # a seed per device
    assert "cannot split 3 seed(s) x 9 envs over 2 devices" in two_devices["refused"]
    t = r["train"]  # train() split over two devices, stopped halfway and resumed
    assert t["rows"] == [3, 3] and t["steps"] == ["0", "256", "512"]
    assert all(a == b for a, b in t["eval_success"])


@pytest.mark.slow
def test_sharded_equals_single_device_in_the_real_env(two_devices):
    check(two_devices["real"]["envs"], axis=1, shard_shape=[1, 4, 26], rtol=1e-4)


def test_more_devices_than_the_machine_has_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train_py.main(["--devices", "64", "--run-dir", str(tmp_path / "r")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--devices must be in 1.." in err[0], err
    assert not (tmp_path / "r").exists()
