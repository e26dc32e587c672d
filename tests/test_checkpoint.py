"""Checkpoints: leaves keyed by tree path (a field added later does not strand a run), the
replay buffer only in the latest checkpoint, a failed write (full disk) leaves the previous
one usable, and configs of older versions still read."""

import dataclasses
import errno
import json

import jax
import numpy as np
import orbax.checkpoint as ocp
import pytest
from flax import struct

from stub_env import CONFIG as STUB
from stub_env import TINY, StubEnv
from uavjax import checkpoint, training
from uavjax.agents.config import TrainConfig

CFG = TrainConfig(env=STUB, mlp_hidden=16, num_envs=2, buffer_size=64)


@struct.dataclass
class Old:
    params: dict
    buffer: dict


@struct.dataclass
class New:  # Old with a field added (and its fields in another order)
    ep_count: np.ndarray
    buffer: dict
    params: dict


def test_leaves_are_keyed_by_path_and_an_added_field_starts_from_its_initial_value(tmp_path):
    old = Old(params={"w": np.arange(3.0), "b": np.ones(2)}, buffer={"obs": np.arange(8.0)})
    checkpoint.save(tmp_path, 10, old, old.params, CFG)
    template = New(ep_count=np.full(4, 7), buffer={"obs": np.zeros(8)},
                   params={"w": np.zeros(3), "b": np.zeros(2)})
    notes = []
    step, new = checkpoint.restore_state(tmp_path, template, report=notes.append)
    assert step == 10
    np.testing.assert_array_equal(new.params["w"], old.params["w"])
    np.testing.assert_array_equal(new.buffer["obs"], old.buffer["obs"])
    np.testing.assert_array_equal(new.ep_count, 7)  # the template's value
    assert len(notes) == 1 and "predates ep_count" in notes[0]

    wrong = template.replace(params={"w": np.zeros(4), "b": np.zeros(2)})
    with pytest.raises(checkpoint.CheckpointError, match=r"has params\.w of shape \(3,\) "
                                                         r"where this run has \(4,\)"):
        checkpoint.restore_state(tmp_path, wrong)


def test_a_checkpoint_keyed_by_position_is_refused_in_one_line(tmp_path):
    """What uavjax wrote before path keys: leaves named "0", "1", ..."""
    with ocp.CheckpointManager((tmp_path / "checkpoints").absolute(),
                               options=ocp.CheckpointManagerOptions(create=True)) as mngr:
        mngr.save(5, args=ocp.args.Composite(
            state=ocp.args.StandardSave({"0": np.zeros(3), "1": np.ones(2)}),
            config=ocp.args.JsonSave(CFG.to_json())))
    template = Old(params={"w": np.zeros(3)}, buffer={"obs": np.zeros(2)})
    with pytest.raises(checkpoint.CheckpointError, match="keys its state by position"):
        checkpoint.restore_state(tmp_path, template)


def test_only_the_latest_checkpoint_keeps_the_replay_buffer(tmp_path):
    cfg = TINY
    training.train(cfg, tmp_path, progress=False, env=StubEnv())
    steps = sorted(checkpoint.size_bytes(tmp_path))
    assert steps == [256, 512]
    older, latest = (tmp_path / "checkpoints" / str(s) for s in steps)
    assert not (older / checkpoint.BUFFER).exists() and (latest / checkpoint.BUFFER).is_dir()
    assert (older / "policy").is_dir() and (older / "state").is_dir()
    sizes = checkpoint.size_bytes(tmp_path)
    obs_bytes = cfg.buffer_size * STUB.num_beams * 4
    assert sizes[512] > sizes[256] + obs_bytes  # the buffer's observations at least


def test_keep_checkpoints_keeps_every_policy_and_eval_picks_one(tmp_path, capsys):
    """--keep-checkpoints: every checkpoint stays (the buffer only in the latest), and
    load_policy / eval.py --step read any of them; a step the run lacks is one line."""
    import eval as eval_py
    from test_cli import one_line_exit_2
    from uavjax.policy import load_policy

    # a checkpoint after every chunk (without the option the last two stay: the test above)
    cfg = dataclasses.replace(TINY, eval_every=16 * 8, keep_checkpoints=True)
    every = tmp_path / "every"
    training.train(cfg, every, progress=False, env=StubEnv())
    assert checkpoint.all_steps(every) == [128, 256, 384, 512]
    with_buffer = [s for s in checkpoint.all_steps(every)
                   if (every / "checkpoints" / str(s) / checkpoint.BUFFER).exists()]
    assert with_buffer == [512]
    first, last = load_policy(every, step=128), load_policy(every)
    assert (first.step, last.step) == (128, 512)

    def flat(policy):
        return np.concatenate([np.ravel(x) for x in jax.tree.leaves(policy.params)])

    assert not np.array_equal(flat(first), flat(last))  # trained in between
    with pytest.raises(checkpoint.CheckpointError,
                       match=r"no checkpoint 100 in .* \(its checkpoints: 128, 256, 384, 512\)"):
        load_policy(every, step=100)
    line = one_line_exit_2(eval_py.main, ["--run-dir", str(every), "--step", "100"], capsys)
    assert "no checkpoint 100" in line
    line = one_line_exit_2(eval_py.main, ["--approach", "bug2", "--step", "128"], capsys)
    assert "--step picks a checkpoint of --run-dir RUN" in line


def test_a_full_disk_ends_the_run_in_one_line_and_keeps_the_last_checkpoint(tmp_path,
                                                                            monkeypatch):
    cfg = TINY
    real_save = ocp.CheckpointManager.save
    calls = []

    def save_until_the_disk_is_full(self, step, *args, **kw):
        calls.append(step)
        if len(calls) == 2:  # the second checkpoint's write fails
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_save(self, step, *args, **kw)

    monkeypatch.setattr(ocp.CheckpointManager, "save", save_until_the_disk_is_full)
    with pytest.raises(checkpoint.CheckpointWriteError) as err:
        training.train(cfg, tmp_path, progress=False, env=StubEnv())
    message = str(err.value)
    assert "\n" not in message and "No space left on device" in message
    assert "the last complete checkpoint is step 256" in message
    monkeypatch.setattr(ocp.CheckpointManager, "save", real_save)
    training.train(cfg, tmp_path, resume=True, progress=False, env=StubEnv())
    assert checkpoint.latest_step(tmp_path) == cfg.total_steps


def test_configs_of_runs_before_the_config_tree_still_read(tmp_path):
    flat = {k: v for k, v in CFG.to_json().items() if k != "env"}
    flat |= {"scenario": 1, "task": "nav", "wind": False, "episode_length": 20,
             "env_overrides": {"num_beams": 4, "target_z_range": [0.5, 4.0]}}
    cfg = TrainConfig.from_json(json.loads(json.dumps(flat)))
    assert cfg.env == dataclasses.replace(STUB, target_z_range=(0.5, 4.0)) == STUB
    assert TrainConfig.from_json(json.loads(json.dumps(CFG.to_json()))) == CFG
    with pytest.raises(ValueError, match=r"unknown option\(s\) in config.env: lidar_hz"):
        TrainConfig.from_json(CFG.to_json() | {"env": {"lidar_hz": 5}})


def test_init_from_starts_a_new_run_from_another_runs_learner(tmp_path):
    source, tuned = tmp_path / "source", tmp_path / "tuned"
    training.train(TINY, source, progress=False, env=StubEnv())
    # Same shapes, another world: fresh envs and buffer, the learner of step 512.
    cfg = dataclasses.replace(TINY, init_from=str(source), total_steps=2 * 16 * 8)
    training.train(cfg, tuned, progress=False, env=StubEnv())
    first = np.genfromtxt(tuned / "progress.csv", delimiter=",", names=True)[0]
    last = np.genfromtxt(source / "progress.csv", delimiter=",", names=True)[-1]
    assert first["step"] == 0 and last["step"] == TINY.total_steps
    # the untrained run's first evaluation is the source's last: the same actor, episodes
    for key in ("eval_success", "eval_return", "eval_collision"):
        assert first[key] == last[key]
    template = training.seed_state(training.make_trainer(TINY, StubEnv()).init(), 0)
    _, old = checkpoint.restore_state(source, template)
    step, new = checkpoint.restore_state(tuned, template)
    assert step == cfg.total_steps and int(new.env_steps) == 2 * 16
    assert 0 < int(new.updates) < int(old.updates)  # its counters start from 0
    assert TrainConfig.from_json(json.loads((tuned / "config.json").read_text())).init_from \
        == str(source)

    for bad, match in ((tmp_path / "nowhere", "run directory not found"),
                       (tuned, None)):
        wrong = dataclasses.replace(cfg, init_from=str(bad), mlp_hidden=16)
        with pytest.raises(checkpoint.CheckpointError) as err:
            training.train(wrong, tmp_path / "other", progress=False, env=StubEnv())
        message = str(err.value)
        assert "\n" not in message and message.startswith(f"cannot start from {bad}")
        assert (match or "mlp_hidden=32, not 16 (give --mlp-hidden 32)") in message
        assert not (tmp_path / "other").exists()  # refused before anything was made
