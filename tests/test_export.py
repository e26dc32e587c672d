"""ONNX export (`python -m uavjax.export`): onnxruntime against `load_policy` on recorded
observations, for an LSTM and an MLP agent, and the command's bad inputs."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import onnx
import onnxruntime as ort
import pytest
from conftest import WRAPPED_LENGTH, wrapped
from test_eval import fake_run

from uavjax import export
from uavjax.agents.networks import reset_carry
from uavjax.policy import load_policy

STEPS = 16  # x 64 envs: 1 024 recorded observations


def recorded_observations(windy2, policy):
    """(STEPS, 64, 26) observations of scenario 2 flown by `policy`, with the episode
    starts (STEPS, 64) where the carry restarts from zeros."""
    reset, step = wrapped(windy2, WRAPPED_LENGTH)
    state = reset(jax.random.split(jax.random.PRNGKey(3), 64))
    carry = policy.initial_carry((64,))
    first = np.ones(64, bool)
    obs, starts = [], []
    for _ in range(STEPS):
        obs.append(np.asarray(state.obs))
        starts.append(first)
        action, carry = policy(state.obs, carry)
        state = step(state, action)
        first = np.asarray(state.done) > 0
        carry = reset_carry(carry, jnp.asarray(first))
    return np.stack(obs), np.stack(starts)


@pytest.mark.slow
@pytest.mark.parametrize("algo,net", [("td3", "lstm"), ("sac", "mlp")])
def test_onnx_policy_matches_load_policy(tmp_path, windy2, algo, net):
    run = fake_run(tmp_path / "run", algo=algo, net=net, env={"scenario": 2})
    assert export.main([str(run), "--out", str(tmp_path / "p.onnx")]) == 0
    model = onnx.load(str(tmp_path / "p.onnx"))
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["approach"] == {"lstm": "3DDC-D", "mlp": "3DNDRL-S"}[net]
    assert json.loads(meta["sensor_faults"]) == {  # trained without sensor faults
        "lidar_noise_std": 0.0, "lidar_bias": 0.0, "beam_dropout": 0.0,
        "dropout_reads": "max", "stuck_beam": None, "target_noise_std": 0.0,
        "velocity_noise_std": 0.0}
    assert json.loads(meta["dynamics_randomisation"]) == {}  # the nominal vehicle
    session = ort.InferenceSession(str(tmp_path / "p.onnx"))
    names = [i.name for i in session.get_inputs()]
    assert names == (["obs", "carry_c", "carry_h"] if net == "lstm" else ["obs"])

    policy = load_policy(run)
    obs, starts = recorded_observations(windy2, policy)
    assert obs.shape[0] * obs.shape[1] >= 1000 and np.all(np.isfinite(obs))
    carry = policy.initial_carry((64,))
    onnx_carry = [np.zeros((64, 32), np.float32)] * 2 if net == "lstm" else []
    worst = 0.0
    for t in range(STEPS):  # the carry fed back step by step on both sides
        carry = reset_carry(carry, jnp.asarray(starts[t]))
        onnx_carry = [np.where(starts[t][:, None], 0.0, c).astype(np.float32)
                      for c in onnx_carry]
        expected, carry = policy(jnp.asarray(obs[t]), carry)
        out = session.run(None, dict(zip(names, [obs[t], *onnx_carry])))
        action, onnx_carry = out[0], out[1:]
        worst = max(worst, float(np.abs(action - np.asarray(expected)).max()))
        for mine, theirs in zip(onnx_carry, jax.tree.leaves(carry)):
            np.testing.assert_allclose(mine, theirs, atol=1e-5)
    assert worst < 1e-5
    assert np.ptp(obs[..., :20]) > 0  # the lidar saw something: real observations

    single = session.run(None, dict(zip(names, [obs[0, :1]] + [c[:1] * 0 for c in onnx_carry])))
    assert single[0].shape == (1, 3)  # a dynamic batch: one drone at a time


def test_export_bad_inputs(tmp_path, capsys):
    def fails(*argv, match):
        with pytest.raises(SystemExit) as e:
            export.main([str(a) for a in argv])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert match in err and len(err.strip().splitlines()) == 1, err

    fails(tmp_path / "missing", match="run directory not found")
    (tmp_path / "empty").mkdir()
    fails(tmp_path / "empty", "--out", tmp_path / "x.onnx", match="no checkpoint in")
    run = fake_run(tmp_path / "run")
    (tmp_path / "taken.onnx").write_text("x")
    fails(run, "--out", tmp_path / "taken.onnx", match="pass --overwrite")
    (tmp_path / "file").write_text("x")
    fails(run, "--out", tmp_path / "file" / "p.onnx", match="is a file, not a folder")
    fails(run, "--out", tmp_path, match="is a folder")
