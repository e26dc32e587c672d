"""The seed axis (training.train_group, `train.py --seeds`): seed k of a group starts where
the one-seed run of seed k starts and follows it as far as floating point allows; a group
resumes all its seeds, also after a kill between two seeds' checkpoint writes (a SIGTERM
there waits for the other seeds' checkpoints; --init-from such a group takes the step all
seeds hold); train.py --seeds end to end. In the stub env."""

import csv
import dataclasses
import os
import signal

import jax
import numpy as np
import pytest

import train as train_py
from stub_env import TINY, StubEnv, tiny
from test_cli import as_options, one_line_exit_2
from uavjax import checkpoint, launch, training
from uavjax.agents.replay import Transition

SEEDS = (3, 0, 5)


def rows(path, drop=("wall_s", "steps_per_s")):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


def group(cfg, run_dir, seeds=SEEDS, **kw):
    return training.train_group(cfg, seeds, run_dir, progress=False, env=StubEnv(cfg.env), **kw)


@pytest.mark.slow  # (the fast tier keeps the seed axis' branch and refusal tests)
def test_seed_k_of_a_group_starts_as_the_one_seed_run_and_follows_it():
    cfg = TINY
    trainer = training.shared_trainer(cfg, StubEnv(cfg.env))  # the group tests' trainer
    both = trainer.init(SEEDS)
    assert np.shape(both.env_steps) == (len(SEEDS),)
    alone = [trainer.init(s) for s in SEEDS]
    for k in range(len(SEEDS)):  # params, envs, buffer, rng: bit for bit
        for x, y in zip(jax.tree.leaves(training.seed_state(both, k)),
                        jax.tree.leaves(training.seed_state(alone[k], 0))):
            np.testing.assert_array_equal(x, y)
    assert not np.array_equal(both.params.critic["params"]["Dense_0"]["kernel"][0],
                              both.params.critic["params"]["Dense_0"]["kernel"][1])

    # Two chunks: acting, env steps, replay and 2 x 16 updates per seed.
    outs_both, outs_alone = [], [[] for _ in SEEDS]
    for _ in range(2):
        both, out = trainer.chunk(both)
        outs_both.append(out)
        for k in range(len(SEEDS)):
            alone[k], out = trainer.chunk(alone[k])
            outs_alone[k].append(out)
    for k in range(len(SEEDS)):
        a, b = training.seed_state(both, k), training.seed_state(alone[k], 0)
        # The first transitions (uniform actions, env physics): the same to float32 rounding
        # (XLA vectorises 24 envs and 8 envs differently: measured, a few elements 1 ulp off).
        first = lambda s: jax.tree.map(lambda x: x[:, :8], s.buffer.experience)  # noqa: E731
        for x, y in zip(jax.tree.leaves(first(a)), jax.tree.leaves(first(b))):
            np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-7)
        # After 32 updates the batched kernels may round differently: close, not equal.
        for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params)):
            np.testing.assert_allclose(x, y, rtol=1e-3, atol=1e-5)
        assert int(a.updates) == int(b.updates) == 2 * cfg.chunk_steps - cfg.sample_length + 1
        for o_both, o_alone in zip(outs_both, outs_alone[k]):
            np.testing.assert_array_equal(o_both["done"][:, k], o_alone["done"][:, 0])
            np.testing.assert_allclose(o_both["critic_loss"][k], o_alone["critic_loss"][0],
                                       rtol=1e-3)


@pytest.mark.slow
def test_group_writes_a_normal_run_per_seed_and_resumes_after_a_kill(tmp_path, monkeypatch,
                                                                     capsys):
    import uavjax

    whole, killed = tmp_path / "whole", tmp_path / "killed"
    final = group(TINY, whole)
    assert training.group_seeds(whole) == sorted(SEEDS) and len(final) == len(SEEDS)
    for s in SEEDS:
        run = training.seed_dir(whole, s)
        assert checkpoint.read_config(run).seed == s
        assert checkpoint.latest_step(run) == TINY.total_steps
        assert uavjax.load_policy(run).config.seed == s  # a run as any other
    # A group of one seed is the one-seed run of that seed.
    training.train(dataclasses.replace(TINY, seed=SEEDS[1]), tmp_path / "alone",
                   progress=False, env=StubEnv(TINY.env))
    assert (rows(tmp_path / "alone" / "episodes.csv")
            == rows(training.seed_dir(whole, SEEDS[1]) / "episodes.csv"))

    real_save = checkpoint.save
    saves = []

    def save_then_die(run_dir, step, *args, **kw):
        saves.append((run_dir.name, step))
        if len(saves) == len(SEEDS) + 2:  # 2nd checkpoint: after the 1st seed's, before the 2nd's
            raise KeyboardInterrupt
        real_save(run_dir, step, *args, **kw)

    monkeypatch.setattr(checkpoint, "save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        group(TINY, killed)
    monkeypatch.setattr(checkpoint, "save", real_save)
    first, second = TINY.eval_every, 2 * TINY.eval_every
    latest = [checkpoint.latest_step(training.seed_dir(killed, s)) for s in SEEDS]
    assert latest == [second, first, first]  # the seeds' checkpoints disagree

    # Fine-tuning from that group starts every seed at the step all of them hold.
    group(dataclasses.replace(TINY, init_from=str(killed), total_steps=first), tmp_path / "ft")
    notes = [line for line in capsys.readouterr().err.splitlines() if "starts from" in line]
    assert notes == [f"note: seed {s} starts from the learner of "
                     f"{training.seed_dir(killed, s)} at step {first}" for s in SEEDS]

    group(TINY, killed, resume=True)
    for s in SEEDS:
        a, b = training.seed_dir(whole, s), training.seed_dir(killed, s)
        for name in ("progress.csv", "episodes.csv"):
            assert rows(a / name) == rows(b / name), (s, name)
        template = training.seed_state(training.make_trainer(TINY, StubEnv()).init(),
                                       0)
        for x, y in zip(jax.tree.leaves(checkpoint.restore_state(a, template)[1]),
                        jax.tree.leaves(checkpoint.restore_state(b, template)[1])):
            np.testing.assert_array_equal(x, y)


@pytest.mark.slow
def test_a_sigterm_while_a_group_saves_stops_once_every_seed_holds_the_step(tmp_path,
                                                                           monkeypatch):
    """train.py's SIGTERM handler, run between two seeds' checkpoints of a step (as a `kill`
    may land), lets the other seeds' checkpoints of that step be written, then stops the
    group before its next chunk; the group resumes to the end."""
    real_save = checkpoint.save
    saves = []

    def save_then_kill(run_dir, step, *args, **kw):
        saves.append(step)
        if len(saves) == 2:  # after the first seed's checkpoint of the first step
            os.kill(os.getpid(), signal.SIGTERM)
        real_save(run_dir, step, *args, **kw)

    previous = signal.signal(signal.SIGTERM, launch._on_sigterm)
    monkeypatch.setattr(checkpoint, "save", save_then_kill)
    try:
        with pytest.raises(training.Stopped):
            group(TINY, tmp_path / "g")
    finally:
        signal.signal(signal.SIGTERM, previous)
        training.STOP.clear()
        monkeypatch.setattr(checkpoint, "save", real_save)
    first = TINY.eval_every
    assert saves == [first] * len(SEEDS)  # every seed's, and no chunk after them
    for s in SEEDS:
        run = training.seed_dir(tmp_path / "g", s)
        assert checkpoint.latest_step(run) == first
        assert rows(run / "progress.csv")[-1]["step"] == str(first)
    assert not training.SAVING.is_set()
    group(TINY, tmp_path / "g", resume=True)
    assert [checkpoint.latest_step(training.seed_dir(tmp_path / "g", s)) for s in SEEDS] == \
        [TINY.total_steps] * len(SEEDS)


@pytest.mark.slow
def test_train_seeds_trains_a_group_and_resume_continues_it(tmp_path, capsys, monkeypatch):
    """`--seeds` through train.py (in the stub env, TINY's sizes and SEEDS' count: the
    trainer of the group tests above): one run directory per seed, and `--resume GROUP`
    continues every seed; `--seeds` with it is refused."""
    real = training.execute
    monkeypatch.setattr(training, "execute", lambda run, *a, **kw: real(
        run, *a, **(kw | {"env": StubEnv(run.config.env)})))
    group = tmp_path / "group"
    short = dataclasses.replace(TINY, total_steps=2 * 16 * 8)
    assert train_py.main([*as_options(short), "--seeds", "3,0,5", "--run-dir", str(group),
                          "--no-progress"]) == 0
    assert "seeds 3,0,5 ->" in capsys.readouterr().out
    assert training.group_seeds(group) == sorted(SEEDS)
    assert train_py.main(["--resume", str(group), "--total-steps", str(TINY.total_steps),
                          "--no-progress"]) == 0
    for s in SEEDS:
        assert checkpoint.latest_step(group / f"seed{s}") == TINY.total_steps
        assert checkpoint.read_config(group / f"seed{s}").seed == s
    assert "drop --seeds" in one_line_exit_2(
        train_py.main, ["--resume", str(group), "--seeds", "0,3"], capsys)


def successes(run_dir) -> list[float]:
    return [float(r["eval_success"]) for r in rows(run_dir / "progress.csv")]


@pytest.mark.slow
def test_the_stop_rule_ends_a_seed_while_the_group_goes_on(tmp_path, capsys):
    """--stop-success T --stop-evals 1 on TINY's group of SEEDS (the trainer of the tests
    above; their evaluations differ: one seed reaches a success that another never does): a
    seed whose evaluation reaches T ends there (its checkpoint of that step its last,
    progress.csv's `stopped` saying why) while the others go on to the end, the stopped
    seed's rows those of the run without the rule; a resume trains only the seeds that go
    on, and a sweep's planning counts the stopped seed as done."""
    no_rule = dataclasses.replace(TINY, eval_every=128)
    group(no_rule, tmp_path / "plain")
    history = {s: successes(training.seed_dir(tmp_path / "plain", s)) for s in SEEDS}
    # The best seed's best evaluation after the first (not reached by every seed).
    first = max(SEEDS, key=lambda s: max(history[s][1:-1]))
    target = max(history[first][1:-1])
    assert any(max(h[1:]) < target for h in history.values()), history
    rule = dataclasses.replace(no_rule, stop_success=target, stop_evals=1)
    group(rule, tmp_path / "rule")
    for s in SEEDS:
        run = training.seed_dir(tmp_path / "rule", s)
        got, plain = successes(run), history[s]
        reached = [i for i, v in enumerate(plain) if i > 0 and v >= target]  # trained
        if reached and reached[0] < len(plain) - 1:  # stops there; its rows as without it
            stop = reached[0]
            assert got == plain[:stop + 1]
            assert checkpoint.latest_step(run) == 128 * stop
            assert rows(run / "progress.csv")[-1]["stopped"] == \
                f"success held {target:g} for 1 evaluation"
        else:  # to the end
            assert checkpoint.latest_step(run) == no_rule.total_steps
            assert rows(run / "progress.csv")[-1]["stopped"] in ("total steps",
                                                                 f"success held {target:g} "
                                                                 "for 1 evaluation")
    assert checkpoint.latest_step(training.seed_dir(tmp_path / "rule", first)) < \
        no_rule.total_steps
    # Resumed longer, only the seeds that went on train; the stopped one stays as it was.
    before = rows(training.seed_dir(tmp_path / "rule", first) / "progress.csv")
    longer = dataclasses.replace(rule, total_steps=no_rule.total_steps + 256)
    final = group(longer, tmp_path / "rule", resume=True)
    assert rows(training.seed_dir(tmp_path / "rule", first) / "progress.csv") == before
    assert final[SEEDS.index(first)]["stopped"].startswith("success held")


@pytest.mark.slow
def test_a_group_refuses_repeated_seeds_and_a_taken_directory(tmp_path):
    with pytest.raises(ValueError, match="distinct"):
        group(TINY, tmp_path, seeds=(1, 1))
    cfg = dataclasses.replace(TINY, total_steps=16 * 8)  # one chunk, one checkpoint
    group(cfg, tmp_path, seeds=(0, 1, 2))  # as many seeds as SEEDS: the same trainer
    with pytest.raises(checkpoint.CheckpointError, match="already holds a run"):
        group(cfg, tmp_path, seeds=(2, 3, 4))


def _conds(jaxpr) -> int:
    """The `cond` primitives in a jaxpr, nested ones included."""
    count = 0
    for eqn in jaxpr.eqns:
        count += eqn.primitive.name == "cond"
        for param in eqn.params.values():
            for sub in param if isinstance(param, (tuple, list)) else (param,):
                inner = getattr(sub, "jaxpr", None)
                if inner is not None:
                    count += _conds(getattr(inner, "jaxpr", inner))
    return count


@pytest.mark.slow
def test_the_seed_axis_keeps_every_branch_a_branch():
    """Under vmap a lax.cond on a batched predicate becomes a select that runs both sides.
    The learning-start switch, TD3's policy delay and the auto-reset stay `cond`s with 3
    seeds, as with one."""
    cfg = TINY
    trainer = training.make_trainer(cfg, StubEnv(cfg.env))
    counts = [_conds(jax.make_jaxpr(trainer._chunk)(trainer.init(list(range(n)))).jaxpr)
              for n in (1, 3)]
    assert counts[0] == counts[1] >= 3, counts


@pytest.mark.slow
def test_the_policy_delay_updates_as_a_reference_loop_does():
    """TD3 (delay 2): `_learn`'s updates of two seeds, one `cond` per update, against a
    reference loop that runs the actor and target step after even critic updates; 3 per env
    step, from an even and from an odd counter (one compile of each: the counter is traced)."""
    cfg = tiny(algo="td3", net="mlp", updates_per_step=3)
    trainer = training.make_trainer(cfg, StubEnv(cfg.env))
    agent = trainer.agent
    # a buffer to sample from: 16 steps of random transitions in every env of both seeds
    rng = np.random.default_rng(0)
    uniform = lambda *tail: rng.uniform(-1, 1, (2, cfg.num_envs, 16, *tail)  # noqa: E731
                                        ).astype(np.float32)
    steps = Transition(obs=uniform(agent.obs_size), action=uniform(3), reward=uniform(),
                       terminal=np.zeros((2, cfg.num_envs, 16), np.float32),
                       next_obs=uniform(agent.obs_size),
                       first=(uniform() > 0.8).astype(np.float32), carry=())
    first = trainer.init([0, 1])
    first = first.replace(buffer=jax.jit(jax.vmap(trainer.buffer.add))(first.buffer, steps))
    key = jax.numpy.stack([jax.random.PRNGKey(s) for s in (7, 8)])
    learn = jax.jit(trainer._learn)
    jaxpr = jax.make_jaxpr(trainer._learn)(first.params, first.opt, first.buffer, key,
                                           first.updates)
    assert _conds(jaxpr.jaxpr) == 1

    @jax.jit
    def reference(params, opt, buffer, key, updates):
        for i, k in enumerate(jax.numpy.moveaxis(jax.vmap(
                lambda k: jax.random.split(k, 3))(key), 1, 0)):
            k_sample, k_critic, k_actor = jax.numpy.moveaxis(
                jax.vmap(lambda k: jax.random.split(k, 3))(k), 1, 0)
            seq = jax.vmap(trainer.buffer.sample)(buffer, k_sample).experience
            params, opt, _ = jax.vmap(agent.critic_step)(params, opt, seq, k_critic)
            params, opt = jax.lax.cond(
                (updates[0] + i) % 2 == 0,
                lambda a: jax.vmap(agent.actor_step)(*a, seq, k_actor)[0], lambda a: a,
                (params, opt))
        return params, opt, updates + 3

    moved = lambda a, b: any(not np.array_equal(x, y)  # noqa: E731
                             for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    for ts in (first, first.replace(updates=first.updates + 1)):  # even, then odd
        assert int(ts.updates[0]) % 2 == (ts is not first)
        got = learn(ts.params, ts.opt, ts.buffer, key, ts.updates)[:3]
        want = reference(ts.params, ts.opt, ts.buffer, key, ts.updates)
        np.testing.assert_array_equal(got[2], want[2])
        for x, y in zip(jax.tree.leaves(got[:2]), jax.tree.leaves(want[:2])):
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-6)
        assert moved(got[0].actor, ts.params.actor) and moved(got[0].target_critic,
                                                             ts.params.target_critic)


@pytest.mark.slow  # tracing the MJX step alone takes about 15 s
def test_the_real_env_traces_through_a_group():
    """The MJX env's state (zero-size leaves included) through the seeds' flat env batch:
    shapes only (jax.eval_shape traces, compiles nothing)."""
    from uavjax.agents.config import approach_config

    cfg = approach_config("3DDC-D", num_envs=4, buffer_size=4096, mlp_hidden=32)
    trainer = training.make_trainer(cfg)
    keys = jax.numpy.stack([jax.random.PRNGKey(s) for s in (0, 1)])
    state = jax.eval_shape(trainer._init, keys)
    after, out = jax.eval_shape(trainer._chunk, state)
    assert after.env_state.obs.shape == (2, 4, trainer.agent.obs_size)
    assert out["done"].shape == (cfg.chunk_steps, 2, 4) and out["finite"].shape == (2,)
