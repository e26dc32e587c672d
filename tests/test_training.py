"""The training loop end to end: resume == uninterrupted, checkpoints refused when they do
not fit, NaN stops training, load_policy, the reward plot (all in the stub env, fast), and
learning on an easy case of the real env and train.py end to end in it (slow)."""

import csv
import dataclasses
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import train as train_py
import uavjax
from conftest import learning_config
from test_cli import as_options, one_line_exit_2
from stub_env import CONFIG as STUB
from stub_env import TINY, StubEnv, tiny
from benchmarks import bench, reliability
from uavjax import checkpoint, training
from uavjax.agents.config import Stage, TrainConfig
from uavjax.plot import moving_average, reward_figure, success_figure
from uavjax.runlog import RunLog


def read_rows(path, drop=("wall_s", "steps_per_s")):
    with open(path) as f:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(f)]


def train(cfg, run_dir, **kw):
    return training.train(cfg, run_dir, progress=False, env=StubEnv(cfg.env), **kw)


def types(tree) -> list:
    """Every leaf's shape, dtype and weak type: what the jitted chunk is compiled for."""
    return [jax.typeof(x) for x in jax.tree.leaves(tree)]


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_short_run_learns_to_reach_near_targets(algo, tmp_path):
    """The real env, scenario 1, no wind, targets 1-1.7 m from the start (conftest.NEAR).
    Within 32 000 transitions (8 000 updates of small nets) the deterministic evaluation on
    64 fixed episodes goes from the untrained policy's (0-15 %) to most of them. Trained in
    stages of 8 000 (each resuming the last), stopped at the first that gets there (measured:
    100 % at 16 000 for sac, at 24 000 for td3; 0 % for td3 at 16 000)."""
    for total in range(16_000, 32_001, 8_000):
        cfg = learning_config(algo, total_steps=total, eval_every=8_000)
        final = training.train(cfg, tmp_path, resume=total > 16_000, progress=False)
        rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
        bar = max(0.7, float(rows[0]["eval_success"]) + 0.5)
        if final["eval_success"] >= bar:
            break
    assert int(rows[0]["step"]) == 0 and int(rows[-1]["step"]) == total
    assert final["eval_success"] >= bar, rows


@pytest.mark.slow
def test_train_runs_resumes_and_refuses_a_mismatched_resume(tmp_path, capsys):
    """train.py in-process with the shapes of the td3 learning run above (in this file, so
    that the two share one compiled trainer): two chunks of 800 transitions, then a resume
    to three."""
    run_dir = tmp_path / "run"
    options = as_options(learning_config("td3", total_steps=1600, eval_every=800))
    assert train_py.main([*options, "--run-dir", str(run_dir), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "td3 (lstm), scenario 1, nav, no wind, 16 envs, 1,600 steps" in out
    assert "eval success" in out and "Failed to import warp" not in out
    for name in ("config.json", "progress.csv", "episodes.csv", "checkpoints", "tb"):
        assert (run_dir / name).exists()
    assert [r["step"] for r in csv.DictReader(open(run_dir / "progress.csv"))] == \
        ["0", "800", "1600"]
    # Longer: resume continues from the last checkpoint.
    assert train_py.main(["--resume", str(run_dir), "--total-steps", "2400",
                          "--no-progress"]) == 0
    assert checkpoint.latest_step(run_dir) == 2400
    assert len(list(csv.DictReader(open(run_dir / "episodes.csv")))) > 0
    for args, message in ((["--algo", "sac"], "was trained with algo='td3', not 'sac'"),
                          (["--num-envs", "4"], "was trained with num_envs=16, not 4"),
                          (["--wind"], "was trained with env.wind=False, not True")):
        assert message in one_line_exit_2(train_py.main, ["--resume", str(run_dir), *args],
                                          capsys)
    assert "already holds a run" in one_line_exit_2(
        train_py.main, [*options, "--run-dir", str(run_dir)], capsys)


def from_the_first_step(algo: str, net: str, dtype: str) -> TrainConfig:
    return tiny(algo=algo, net=net, learning_starts=0, matmul_dtype=dtype)


@pytest.mark.parametrize("algo, net, dtype", [  # every algorithm and both nets in the
    ("td3", "lstm", "float32"),                  # loop; the updates of all six pairs are in
    ("sac", "mlp", "bfloat16"),                  # test_agents
    pytest.param("sac", "mlp", "float32", marks=pytest.mark.slow),
    pytest.param("ddpg", "lstm", "float32", marks=pytest.mark.slow)])
def test_every_algorithm_and_net_trains_without_nan(algo, net, dtype):
    cfg = from_the_first_step(algo, net, dtype)
    trainer = training.make_trainer(cfg, StubEnv(cfg.env))
    ts = trainer.init()
    fresh = types(ts)
    learned = 0
    for _ in range(3):
        ts, out = trainer.chunk(ts)
        assert types(ts) == fresh  # the next chunk runs the same compiled program
        assert out["finite"].tolist() == [True] and float(out["learned"]) > 0
        learned += int(out["learned"])
        for key in training.LOSSES:
            assert out[key].shape == (1,) and np.isfinite(out[key][0])
    ts = training.seed_state(ts, 0)
    # Learning starts once the buffer holds a whole sequence (burn-in + L steps).
    assert learned == 3 * cfg.chunk_steps - cfg.sample_length + 1
    assert int(ts.updates) == learned * cfg.updates_per_step
    assert int(ts.env_steps) == 3 * cfg.chunk_steps
    jax.tree.map(lambda x: np.testing.assert_array_equal(np.isfinite(x), True), ts.params)


def test_bench_compare_reads_train_options_and_alternates_two_trainers():
    """`bench compare`'s options are train.py's (learning from the first step), and the two
    chunks are timed in turn: one median per config, B / A their ratio. (Its trainers are
    the two above that the fast tier runs: nothing compiles again.)"""
    cfg = bench.compare_config("bench", "--algo sac --tau 0.05 --batch-size 64")
    assert (cfg.algo, cfg.tau, cfg.batch_size, cfg.learning_starts) == ("sac", 0.05, 64, 0)
    assert bench.compare_config("bench", "--algo sac").critic_lr == 1e-3  # 3DDC-S's preset
    configs = {"A": from_the_first_step("td3", "lstm", "float32"),
               "B": from_the_first_step("sac", "mlp", "bfloat16")}
    row = bench.bench_compare(configs, seeds=1, chunks=3, env=StubEnv(STUB))
    assert row["rounds"] == 3 and 0 <= row["rounds_faster"] <= 3
    assert row["transitions_per_s_A"] > 0 and row["transitions_per_s_B"] > 0
    assert row["ratio"] == row["transitions_per_s_B"] / row["transitions_per_s_A"]


@pytest.mark.slow
def test_same_seed_same_run_other_seed_other_run(tmp_path):
    cfg = dataclasses.replace(TINY, total_steps=2 * 16 * 8)
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        train(dataclasses.replace(cfg, seed=seed), tmp_path / name)
    a, b, c = (read_rows(tmp_path / n / "episodes.csv") for n in "abc")
    assert a == b and a != c
    # The comparison that `python benchmarks/reliability.py kill` makes: logs and every leaf.
    assert reliability._same_run(tmp_path / "a", tmp_path / "b") == []
    assert "episodes.csv differs" in reliability._same_run(tmp_path / "a", tmp_path / "c")


SCHEDULE = (Stage(0, target_xy_range=0.15), Stage(256, fresh_buffer=True, warmup=64))


def test_a_schedules_stage_configs_and_bad_schedules():
    """A stage changes what it sets and nothing else; a stage's warm-up is learning_starts
    counted from its start; stages in order, each a valid env."""
    cfg = dataclasses.replace(TINY, schedule=SCHEDULE)
    assert [cfg.stage_at(s) for s in (0, 255, 256, 10_000)] == [0, 0, 1, 1]
    assert TINY.stage_at(0) is None and cfg.stage_config(None) == TINY
    near, after = cfg.stage_config(0), cfg.stage_config(1)
    assert (near.env.target_xy_range, near.learning_starts) == (0.15, TINY.learning_starts)
    assert dataclasses.replace(near, env=TINY.env, learning_starts=0) == \
        dataclasses.replace(TINY, learning_starts=0)
    assert (after.env, after.learning_starts) == (TINY.env, 320)
    assert TrainConfig.from_json(cfg.to_json()) == cfg  # the stages in config.json
    with pytest.raises(ValueError, match="increasing steps"):
        dataclasses.replace(TINY, schedule=SCHEDULE[::-1])
    with pytest.raises(ValueError, match="target_xy_range must be in"):
        dataclasses.replace(TINY, schedule=(Stage(0, target_xy_range=9.0),))
    with pytest.raises(ValueError, match="warmup must be a non-negative integer"):
        Stage(10, warmup=-1)


@pytest.mark.slow
def test_a_schedule_trains_its_stages_and_evaluates_the_task(tmp_path):
    """In the stub (targets within 1.5 m of the start per axis; episodes of 20 steps, so
    every env starts an episode in each 256-transition stage): the first stage's targets
    lie within its 0.15 m in x, y (the checkpoint of 256), the second's over the env's range
    (512); the second starts with an empty buffer (its first chunk stores 16 steps and, in
    its 64-transition warm-up and before a whole sequence is stored, updates 5 times); the
    evaluations are those of the run without a schedule (the same episodes, the task as
    given); a run stopped at the stage boundary resumes as an uninterrupted one; the
    stages, the resume among them, run one compiled chunk."""
    cfg = dataclasses.replace(TINY, schedule=SCHEDULE, eval_every=128, keep_checkpoints=True)
    train(cfg, tmp_path / "sched")
    train(dataclasses.replace(TINY, eval_every=128, keep_checkpoints=True), tmp_path / "plain")
    template = training.seed_state(training.make_trainer(TINY, StubEnv()).init(), 0)

    def state_at(run, step):
        return checkpoint.restore_state(run, template.replace(buffer=None), step=step)[1]

    def target_offsets(run, step):
        return np.abs(np.asarray(state_at(run, step).env_state.info["target"])
                      - np.asarray(STUB.start, np.float32))

    near, far = target_offsets(tmp_path / "sched", 256), target_offsets(tmp_path / "sched", 512)
    assert np.all(near[:, :2] <= 0.15 + 1e-6) and near[:, 2].max() > 0.15
    assert far[:, :2].max() > 0.5
    assert target_offsets(tmp_path / "plain", 256)[:, :2].max() > 0.5
    before, after = state_at(tmp_path / "sched", 256), state_at(tmp_path / "sched", 384)
    assert int(after.updates) - int(before.updates) == 16 - cfg.sample_length + 1
    sched, plain = (read_rows(tmp_path / n / "progress.csv") for n in ("sched", "plain"))
    assert [r["eval_target_distance"] for r in sched] == \
        [r["eval_target_distance"] for r in plain]
    assert sched != plain  # it trained on other episodes
    train(dataclasses.replace(cfg, total_steps=256), tmp_path / "part")
    train(cfg, tmp_path / "part", resume=True)
    for name in ("progress.csv", "episodes.csv"):
        assert read_rows(tmp_path / "part" / name) == read_rows(tmp_path / "sched" / name)
    _, whole = checkpoint.restore_state(tmp_path / "sched", template)
    _, part = checkpoint.restore_state(tmp_path / "part", template)
    for x, y in zip(jax.tree.leaves(whole), jax.tree.leaves(part)):
        np.testing.assert_array_equal(x, y)
    trainer = training.shared_trainer(cfg, StubEnv(cfg.env))  # the runs' own
    assert trainer.config.schedule == SCHEDULE and trainer.chunk._cache_size() == 1


def test_a_config_of_an_earlier_version_loads_where_its_removed_fields_changed_nothing():
    """Fields since removed (of the run, its env and its stages) are dropped at the value
    at which they changed nothing; at another value the run is refused in one line."""
    data = TINY.to_json() | {"her_ratio": 0.0, "her_horizon": 5}
    data["env"] = data["env"] | {"progress_reward": 0.0, "riser_clearance": 1.0}
    data["schedule"] = [{"start": 0, "target_xy_range": 2.0, "blocked_targets": None,
                         "expl_noise_max": None, "fresh_buffer": False, "warmup": 0}]
    assert TrainConfig.from_json(data) == dataclasses.replace(
        TINY, schedule=(Stage(0, target_xy_range=2.0),))
    for where, name, value in (("env", "progress_reward", 5.0),
                               ("schedule", "blocked_targets", 0.5), (None, "her_ratio", 0.8)):
        bad = TrainConfig.to_json(TINY)
        if where == "env":
            bad["env"] = bad["env"] | {name: value}
        elif where == "schedule":
            bad["schedule"] = [{"start": 0, name: value}]
        else:
            bad[name] = value
        with pytest.raises(ValueError, match=f"trained with {name}={value!r}, an option"):
            TrainConfig.from_json(bad)


def test_a_stop_request_stops_before_the_next_chunk(tmp_path, monkeypatch):
    """training.STOP (set by train.py's SIGTERM handler, whose own raise can be lost in a
    callback) stops the loop after the checkpoint being written, and the run resumes."""
    real_save = checkpoint.save

    def save_then_ask_to_stop(*args, **kw):
        real_save(*args, **kw)
        training.STOP.set()

    monkeypatch.setattr(checkpoint, "save", save_then_ask_to_stop)
    try:
        with pytest.raises(training.Stopped):
            train(TINY, tmp_path / "run")
    finally:
        training.STOP.clear()
        monkeypatch.setattr(checkpoint, "save", real_save)
    assert checkpoint.latest_step(tmp_path / "run") == TINY.chunks_per_eval * \
        TINY.steps_per_chunk < TINY.total_steps
    train(TINY, tmp_path / "run", resume=True)
    assert checkpoint.latest_step(tmp_path / "run") == TINY.total_steps
    assert not training.STOP.is_set()


def test_resume_after_a_kill_equals_an_uninterrupted_run(tmp_path, monkeypatch):
    cfg = TINY
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    train(cfg, whole)

    real_save = checkpoint.save
    calls = []

    def save_then_die(*args, **kw):
        calls.append(args[1])
        if len(calls) == 2:  # killed while writing the second checkpoint
            raise KeyboardInterrupt
        real_save(*args, **kw)

    monkeypatch.setattr(checkpoint, "save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, killed)
    monkeypatch.setattr(checkpoint, "save", real_save)
    assert checkpoint.latest_step(killed) == calls[0] < cfg.total_steps
    train(cfg, killed, resume=True)

    assert checkpoint.latest_step(killed) == checkpoint.latest_step(whole) == cfg.total_steps
    for name in ("progress.csv", "episodes.csv"):
        assert read_rows(killed / name) == read_rows(whole / name)
    template = training.seed_state(training.make_trainer(cfg, StubEnv()).init(), 0)
    _, a = checkpoint.restore_state(whole, template)
    _, b = checkpoint.restore_state(killed, template)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)
    # A restored state has a fresh state's types (none weakly typed): a resume or
    # --init-from runs the chunk that the fresh run compiled, not a second compile.
    assert types(b) == types(template)
    # The run is done: a fresh start there is refused.
    with pytest.raises(checkpoint.CheckpointError, match="already holds a run"):
        train(cfg, whole)


def test_a_resumed_run_whose_log_has_fewer_columns_widens_it(tmp_path):
    """A run started by an older version (fewer progress columns) resumes without losing
    its rows or the new columns."""
    (tmp_path / "progress.csv").write_text("step,eval_success\n0,0.5\n100,0.75\n200,1.0\n")
    (tmp_path / "episodes.csv").write_text("step,return,success,collision,length\n")
    log = RunLog(tmp_path, resume_step=100)
    log.progress({"step": 300, "eval_success": 0.875, "updates": 12})
    log.progress({"step": 400, "eval_success": 1.0, "updates": 16})
    log.close()
    assert read_rows(tmp_path / "progress.csv") == [
        {"step": "0", "eval_success": "0.5", "updates": ""},
        {"step": "100", "eval_success": "0.75", "updates": ""},
        {"step": "300", "eval_success": "0.875", "updates": "12"},
        {"step": "400", "eval_success": "1.0", "updates": "16"}]


def test_checkpoint_round_trip_and_load_policy(tmp_path):
    cfg = dataclasses.replace(TINY, total_steps=2 * 16 * 8)
    train(cfg, tmp_path)
    trainer = training.make_trainer(cfg, StubEnv())
    step, state = checkpoint.restore_state(tmp_path, training.seed_state(trainer.init(), 0))
    assert step == cfg.total_steps and int(state.env_steps) * cfg.num_envs == step

    policy = uavjax.load_policy(tmp_path)
    assert policy.config == cfg and policy.obs_size == 10
    obs = jax.random.uniform(jax.random.PRNGKey(0), (5, 10), maxval=3.0)
    action, carry = policy(obs, policy.initial_carry((5,)))
    expected, _ = trainer.policy(state.params.actor, obs, trainer.agent.initial_carry((5,)))
    np.testing.assert_allclose(action, expected, atol=1e-6)
    assert action.shape == (5, 3) and np.all(np.abs(action) <= 1)
    single, _ = policy(obs[0])  # one observation, carry defaults to zeros
    np.testing.assert_allclose(single, action[0], atol=1e-6)
    _, carry2 = policy(obs, carry)  # the carry moves on
    assert not np.allclose(carry2[1], carry[1])
    with pytest.raises(ValueError, match="observations of size 10"):
        policy(jnp.zeros((4, 26)))


def test_mismatched_missing_or_corrupt_checkpoints_are_refused(tmp_path):
    cfg = dataclasses.replace(TINY, total_steps=2 * 16 * 8)
    run = tmp_path / "run"
    train(cfg, run)
    for other, field in ((dataclasses.replace(cfg, algo="sac"), "algo"),
                         (dataclasses.replace(cfg, net="mlp", seq_len=1, burn_in=0), "net"),
                         (dataclasses.replace(cfg, lstm_size=16), "lstm_size"),
                         (dataclasses.replace(cfg, env=dataclasses.replace(STUB, max_range=5.0)),
                          "env.max_range")):
        with pytest.raises(checkpoint.CheckpointError, match=f"trained with {field}="):
            train(other, run, resume=True)
    with pytest.raises(checkpoint.CheckpointError, match="run directory not found"):
        uavjax.load_policy(tmp_path / "nothing")
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        train(cfg, tmp_path / "empty", resume=True)
    (tmp_path / "file").write_text("")
    with pytest.raises(checkpoint.CheckpointError, match="run directory .* is unusable"):
        train(cfg, tmp_path / "file" / "run")

    corrupt = tmp_path / "corrupt"
    shutil.copytree(run, corrupt)
    step_dir = corrupt / "checkpoints" / str(checkpoint.latest_step(corrupt))
    for path in (step_dir / "policy").rglob("*"):
        if path.is_file():
            path.write_bytes(b"garbage")
    with pytest.raises(checkpoint.CheckpointError, match="unreadable"):
        uavjax.load_policy(corrupt)


def test_non_finite_training_stops_with_a_clear_error(tmp_path, monkeypatch):
    """A NaN in the critic (here put there by hand, in TINY's compiled trainer) stops the
    run at the first chunk, before anything is saved."""
    real_init = training.Trainer.init

    def poisoned(self, seed=None):
        ts = real_init(self, seed)
        critic = jax.tree.map(lambda x: x.at[...].set(jnp.nan), ts.params.critic)
        return ts.replace(params=ts.params.replace(critic=critic))

    monkeypatch.setattr(training.Trainer, "init", poisoned)
    with pytest.raises(training.NonFiniteError, match=r"non-finite loss or parameters \(seed 0\) "
                                                      "in the chunk ending at step 128"):
        train(TINY, tmp_path)
    assert checkpoint.latest_step(tmp_path) is None  # nothing non-finite was saved


def test_reward_and_success_plots_draw_one_line_per_run(tmp_path):
    np.testing.assert_allclose(moving_average([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
    runs = []
    returns = ([0, 100, -10], [100, 100])
    for k, rets in enumerate(returns):
        run = tmp_path / f"run{k}"
        run.mkdir()
        with open(run / "episodes.csv", "w") as f:
            f.write("step,return,success,collision,length\n")
            f.writelines(f"{100 * (i + 1)},{r},{int(r > 0)},{int(r < 0)},10\n"
                         for i, r in enumerate(rets))
        with open(run / "progress.csv", "w") as f:
            f.write(f"step,wall_s,eval_success\n0,1.0,0.0\n300,120.0,0.{k + 5}\n")
        runs.append(run)
    lines = reward_figure(runs, window=2).axes[0].get_lines()
    assert [line.get_label() for line in lines] == ["run0", "run1"]
    np.testing.assert_allclose(lines[0].get_xdata(), [100, 200, 300])
    np.testing.assert_allclose(lines[0].get_ydata(), [0, 50, 45])
    np.testing.assert_allclose(lines[1].get_ydata(), [100, 100])
    lines = success_figure(runs).axes[0].get_lines()
    assert len(lines) == 2
    np.testing.assert_allclose(lines[1].get_xdata(), [1 / 60, 2.0])  # wall-clock minutes
    np.testing.assert_allclose(lines[1].get_ydata(), [0.0, 0.6])
