"""The training loop: env steps and gradient steps of one or more seeds in one jitted scan.

The state of every seed is a TrainingState; a run stacks them on a leading seed axis
(`train` one seed, `train_group` several: purejaxrl's vmap over seeds), each seed with its
own params, optimiser states, envs, replay buffer and rng, and its own run directory. The
seeds' envs are stepped as one flat batch, and the seeds' updates are vmapped; since the
seeds move in lockstep, the learning-start switch and TD3's policy delay are decided once
for all and stay real branches (a `lax.cond` under vmap would run both).

`train(config, run_dir)` runs `config.num_chunks` jitted chunks. A chunk is a `lax.scan` over
`chunk_steps` vectorised env steps; each env step acts in all `num_envs` envs (the LSTM carry
travels with each env and is zeroed at its episode start), appends one step per env to the
trajectory buffer and then runs `updates_per_step` gradient updates (once the buffer holds
`learning_starts` transitions; before that actions are uniform). Between chunks, in Python:
the progress bar, episodes.csv, and every `eval_every` transitions a deterministic
evaluation of a fixed episode set, a progress.csv/TensorBoard row and an orbax checkpoint.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import functools
import sys
import threading
import time
from pathlib import Path
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from tqdm import tqdm

import uavjax.envs as envs
from uavjax import checkpoint, evaluation, sharding, zoo
from uavjax.agents.config import TrainConfig
from uavjax.agents.learner import Agent, AgentOptState, AgentParams, make_agent
from uavjax.agents.networks import Carry, reset_carry
from uavjax.agents.replay import Transition, make_buffer
from uavjax.checkpoint import group_seeds, seed_dir
from uavjax.envs import scene, variation
from uavjax.errors import UsageError
from uavjax.runlog import WINDOW, RunLog, last_progress_row, progress_column, read_episodes, stopped

# Learner metrics, averaged over a chunk's updates.
LOSSES = ("critic_loss", "actor_loss", "q", "alpha")
# progress.csv columns after the evaluation's: the chunk's throughput and learner metrics.
LEARNER_COLUMNS = ("steps_per_s", "updates", "env_nonfinite") + LOSSES


class NonFiniteError(RuntimeError):
    """Non-finite losses or parameters: training stops instead of training on NaN."""


@struct.dataclass
class TrainingState:
    """One seed's state (what its checkpoint holds); a run stacks its seeds' states on a
    leading axis (`Trainer.init`, `seed_state`, `stack_states`)."""

    params: AgentParams
    opt: AgentOptState
    env_state: Any
    carry: Carry
    first: jnp.ndarray
    """(num_envs,) 1 where env_state.obs starts an episode."""
    buffer: Any
    rng: jax.Array
    env_steps: jnp.ndarray
    """Vectorised env steps taken (transitions / num_envs)."""
    updates: jnp.ndarray
    ep_return: jnp.ndarray


@dataclasses.dataclass
class Trainer:
    """Everything a run needs besides its state: env, agent, buffer and jitted functions."""

    config: TrainConfig
    env: envs.UAVNavEnv
    """The unwrapped env (a UAVNavEnv, or any env with its interface, as the tests' stub)."""
    agent: Agent
    mesh: Any = None
    """A `jax.sharding.Mesh` to split the batch over (uavjax.sharding), or None."""

    def __post_init__(self):
        cfg = self.config
        self.buffer = make_buffer(cfg.num_envs, cfg.buffer_size, cfg.batch_size // cfg.seq_len,
                                  cfg.sample_length)
        self.chunk = jax.jit(self._chunk, donate_argnums=0)
        self._init_jit = jax.jit(self._init)
        self._fresh_jit = jax.jit(self._fresh, donate_argnums=0)
        # The periodic evaluation of every seed's actor on its own episode set.
        self.evaluate = jax.jit(jax.vmap(evaluation.make_rollout(
            self.env, evaluation.on_obs(self.policy), self.agent.initial_carry,
            cfg.eval_episodes,
            constrain=sharding.episode_constraint(self.mesh, cfg.eval_episodes))))

    def policy(self, actor_params, obs, carry):
        """Deterministic action (the evaluation policy)."""
        return self.agent.act(actor_params, obs, carry, jax.random.PRNGKey(0), explore=False)

    def init(self, seeds: int | Sequence[int] | None = None) -> TrainingState:
        """The state before the first step of every seed in `seeds` (default: the config's
        seed), stacked on a leading seed axis; jitted (eager MJX is slow), the seeds traced."""
        return self._init_jit(jnp.stack([jax.random.PRNGKey(s) for s in
                                         self._seeds(seeds)]))

    def eval_keys(self, seeds: int | Sequence[int] | None = None) -> jax.Array:
        """The fixed evaluation episode set of each seed, the same at every evaluation (and
        for every algorithm): (seeds, 2)."""
        return jnp.stack([jax.random.fold_in(jax.random.PRNGKey(s), 0x5EED)
                          for s in self._seeds(seeds)])

    def _seeds(self, seeds) -> list[int]:
        if seeds is None:
            return [self.config.seed]
        return [int(seeds)] if np.ndim(seeds) == 0 else [int(s) for s in seeds]

    def _init(self, keys: jax.Array) -> TrainingState:
        cfg = self.config
        k_agent, k_env, rng = jnp.moveaxis(jax.vmap(lambda k: jax.random.split(k, 3))(keys),
                                           1, 0)
        params, opt = jax.vmap(self.agent.init)(k_agent)
        env_keys = jax.vmap(lambda k: jax.random.split(k, cfg.num_envs))(k_env)
        train_env, _ = self._stage(jnp.zeros((), jnp.int32))
        env_state = self._env(train_env.reset, env_keys)
        seeds = keys.shape[0]
        carry = self.agent.initial_carry((seeds, cfg.num_envs))
        buffer = self._empty_buffers(seeds)
        zeros = jnp.zeros((seeds,), jnp.int32)
        ts = TrainingState(params=params, opt=opt, env_state=env_state, carry=carry,
                           first=jnp.ones((seeds, cfg.num_envs)), buffer=buffer, rng=rng,
                           env_steps=zeros, updates=zeros,
                           ep_return=jnp.zeros((seeds, cfg.num_envs)))
        # Distinct buffers for every leaf (targets start equal to the online nets), since
        # the chunk donates the whole state; none weakly typed (a Python scalar's type), so
        # that a state restored from a checkpoint or after a chunk has the same types and
        # the chunk compiles once for a fresh run, a resume and --init-from alike.
        return sharding.constrain_state(self.mesh, jax.tree.map(
            lambda x: jnp.array(x, dtype=x.dtype, copy=True), ts))

    def _empty_buffers(self, seeds: int):
        """Empty replay buffers of `seeds` seeds (stacked)."""
        obs = jnp.zeros(self.agent.obs_size)
        example = Transition(obs=obs, action=jnp.zeros(3), reward=jnp.zeros(()),
                             terminal=jnp.zeros(()), next_obs=obs, first=jnp.zeros(()),
                             carry=self.agent.initial_carry())
        return jax.vmap(lambda _: self.buffer.init(example))(jnp.arange(seeds))

    def fresh_buffers(self, ts: TrainingState) -> TrainingState:
        """`ts` with every seed's replay buffer emptied (a schedule's stage that starts
        afresh); jitted, placed as the state is."""
        return self._fresh_jit(ts)

    def _fresh(self, ts: TrainingState) -> TrainingState:
        empty = self._empty_buffers(ts.first.shape[0])
        return sharding.constrain_state(self.mesh, ts.replace(buffer=jax.tree.map(
            lambda x, e: jnp.asarray(e, x.dtype), ts.buffer, empty)))

    def _env(self, fn, *args):
        """`fn` of the batched training env on (seeds, envs, ...) arguments: the seeds'
        envs flattened into one batch, so that the auto-reset's branch stays one branch."""
        lead = jax.tree.leaves(args)[0].shape[:2]
        flat = jax.tree.map(lambda x: x.reshape((lead[0] * lead[1],) + x.shape[2:]), args)
        return jax.tree.map(lambda x: x.reshape(lead + x.shape[1:]), fn(*flat))

    def _stage(self, env_steps: jax.Array) -> tuple[Any, Any]:
        """The wrapped training env and the learning start of the chunk whose first
        vectorised env step is `env_steps` (traced): the config's, or those of the schedule's
        stage at that step (`TrainConfig.stage_at`, `stage_config`), picked inside the
        program, so that all of a schedule's stages run one compiled chunk."""
        cfg = self.config
        if not cfg.schedule:
            return envs.wrap_for_training(self.env), cfg.learning_starts
        configs = [cfg.stage_config(i) for i in (None, *range(len(cfg.schedule)))]
        i = jnp.sum(env_steps * cfg.num_envs >= jnp.asarray([s.start for s in cfg.schedule]))
        env = copy.copy(self.env)  # the stage's targets: the range read as an array
        env.config = variation.replace(env.config, {"target_xy_range": jnp.asarray(
            [c.env.target_xy_range for c in configs], jnp.float32)[i]})
        return (envs.wrap_for_training(env),
                jnp.asarray([c.learning_starts for c in configs], jnp.int32)[i])

    # One jitted chunk ----------------------------------------------------------------------
    def _chunk(self, ts: TrainingState):
        iteration = functools.partial(self._iteration, *self._stage(ts.env_steps[0]))
        ts, out = jax.lax.scan(iteration, ts, None, length=self.config.chunk_steps)
        ts = sharding.constrain_state(self.mesh, ts)
        learned = out.pop("learned")
        weight = learned / jnp.maximum(learned.sum(), 1.0)
        losses = {k: jnp.einsum("ts,t->s", out.pop(k), weight) for k in LOSSES}
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x).reshape(x.shape[0], -1), axis=1)
                                    for x in jax.tree.leaves((losses, ts.params))]), axis=0)
        return ts, {**out, **losses, "finite": finite, "learned": learned.sum()}

    def _iteration(self, train_env, learning_starts, ts: TrainingState, _):
        """One vectorised env step of every seed in `train_env`, then its updates (from
        `learning_starts` transitions on: `_stage`'s). The seeds move in
        lockstep (same step counts), so the learning-start switch and the policy delay are
        decided once for all of them and stay real branches under the seeds' vmap."""
        cfg, agent = self.config, self.agent
        rng, k_act, k_rand, k_learn = jnp.moveaxis(
            jax.vmap(lambda k: jax.random.split(k, 4))(ts.rng), 1, 0)
        warmup = ts.env_steps[0] * cfg.num_envs < learning_starts
        action, carry = jax.vmap(functools.partial(agent.act, explore=True))(
            ts.params.actor, ts.env_state.obs, ts.carry, k_act)
        uniform = jax.vmap(lambda k: jax.random.uniform(k, action.shape[1:], minval=-1.0,
                                                        maxval=1.0))(k_rand)
        action = jnp.where(warmup, uniform, action)
        state = self._env(train_env.step, ts.env_state, action)
        done = state.done
        transition = Transition(
            obs=ts.env_state.obs, action=action, reward=state.reward,
            terminal=done * (1.0 - state.info["truncation"]),
            next_obs=state.info["final_obs"], first=ts.first, carry=ts.carry)
        buffer = jax.vmap(self.buffer.add)(ts.buffer,
                                           jax.tree.map(lambda x: x[:, :, None], transition))
        ep_return = ts.ep_return + state.reward
        episode = {"done": done, "return": ep_return, "success": state.metrics["success"],
                   "collision": state.metrics["collision"], "length": state.info["steps"],
                   "nonfinite": jnp.sum(state.metrics["nonfinite"], axis=-1)}

        learn = (~warmup & self.buffer.can_sample(jax.tree.map(lambda x: x[0], buffer))
                 & (cfg.updates_per_step > 0))
        params, opt, updates, metrics = jax.lax.cond(
            learn, self._learn, self._no_learn, ts.params, ts.opt, buffer, k_learn, ts.updates)
        ts = ts.replace(params=params, opt=opt, env_state=state,
                        carry=reset_carry(carry, done > 0), first=done, buffer=buffer,
                        rng=rng, env_steps=ts.env_steps + 1, updates=updates,
                        ep_return=jnp.where(done > 0, 0.0, ep_return))
        return ts, {**episode, **metrics, "learned": learn.astype(jnp.float32)}

    def _learn(self, params, opt, buffer, key, updates):
        agent = self.agent

        def one(carry, k):
            params, opt, updates = carry
            k_sample, k_critic, k_actor = jnp.moveaxis(
                jax.vmap(lambda k: jax.random.split(k, 3))(k), 1, 0)
            seq = jax.vmap(lambda b, k: self.buffer.sample(b, k).experience)(buffer, k_sample)
            params, opt, m = jax.vmap(agent.critic_step)(params, opt, seq, k_critic)
            (params, opt), actor_loss = jax.lax.cond(
                agent.actor_due(updates[0]),
                lambda a: jax.vmap(agent.actor_step)(*a, seq, k_actor),
                lambda a: (a, jnp.zeros(updates.shape)), (params, opt))
            m = {**m, "actor_loss": actor_loss, "alpha": jnp.exp(params.log_alpha)}
            return (params, opt, updates + 1), m

        keys = jnp.moveaxis(jax.vmap(lambda k: jax.random.split(k, self.config.updates_per_step)
                                     )(key), 1, 0)
        (params, opt, updates), m = jax.lax.scan(one, (params, opt, updates), keys)
        return params, opt, updates, jax.tree.map(lambda x: jnp.mean(x, axis=0), m)

    def _no_learn(self, params, opt, buffer, key, updates):
        zeros = jnp.zeros(updates.shape)
        metrics = {**dict.fromkeys(LOSSES, zeros), "alpha": jnp.exp(params.log_alpha)}
        return params, opt, updates, metrics


SAVING = threading.Event()
"""Set while the seeds' evaluation rows and checkpoints of one step are written: train.py's
SIGTERM handler then only sets STOP, so that a `kill` stops the run once every seed holds
the step (a stop between two seeds' checkpoints leaves one seed ahead of the others, which
`--resume` discards)."""

STOP = threading.Event()
"""Set to stop training before its next chunk (train.py's SIGTERM handler sets it: an
exception that a signal handler raises is lost where it lands in a callback such as jax's
gc hook, so the loop checks this flag as well)."""


class Stopped(BaseException):
    """Training stopped by STOP or a signal; a BaseException, as KeyboardInterrupt is, so that
    no `except Exception` on the way turns it into another error. The last checkpoint
    resumes."""


def seed_state(ts: Any, k: int) -> Any:
    """Seed k's slice of a state stacked on the seed axis (what a run's checkpoint holds)."""
    return jax.tree.map(lambda x: x[k], ts)


def stack_states(states: Sequence[Any]) -> Any:
    """The inverse of `seed_state`: per-seed states stacked on a leading seed axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *states)


def make_trainer(config: TrainConfig, env: envs.UAVNavEnv | None = None,
                 devices: int | None = 1) -> Trainer:
    """Trainer of a config, in `env` (default: the UAVNavEnv of `config.env`),
    its batch split over `devices` devices (None: all; uavjax.sharding)."""
    env = env if env is not None else envs.UAVNavEnv(config.env)
    return Trainer(config=config, env=env, agent=make_agent(config, env.config),
                   mesh=sharding.make_mesh(devices))


def shared_trainer(config: TrainConfig, env: envs.UAVNavEnv | None = None,
                   devices: int | None = None) -> Trainer:
    """The Trainer that `train` and `train_group` use for `config`, kept per config less
    what the Python loop, the initial state and the checkpoints take care of (the seed, the
    length, the evaluation period, init_from, keep_checkpoints and the stop rule; the
    trainer takes the seed as an argument): runs of one shape in one process (a resume,
    other seeds, the tests) compile once."""
    return _trainer(dataclasses.replace(config, seed=0, total_steps=1, eval_every=1,
                                        init_from=None, keep_checkpoints=False,
                                        stop_success=None,
                                        stop_evals=TrainConfig.stop_evals),
                    env, devices)


@functools.lru_cache(maxsize=8)
def _trainer(config: TrainConfig, env: envs.UAVNavEnv | None, devices: int | None) -> Trainer:
    return make_trainer(config, env, devices)


def _episode_rows(out: dict, seed: int, first_step: int, num_envs: int) -> list[tuple]:
    """(step, return, success, collision, length) of the episodes that seed index `seed`
    finished in a chunk."""
    done = np.asarray(out["done"][:, seed]) > 0
    rows = []
    for t, e in zip(*np.nonzero(done)):
        step = first_step + (int(t) + 1) * num_envs
        rows.append((step, float(out["return"][t, seed, e]), int(out["success"][t, seed, e]),
                     int(out["collision"][t, seed, e]), int(out["length"][t, seed, e])))
    return rows


def train(config: TrainConfig, run_dir: str | Path, resume: bool = False,
          progress: bool = True, env: envs.UAVNavEnv | None = None,
          devices: int | None = None) -> dict:
    """Train (or, with `resume`, continue) the run of `config.seed` in `run_dir`; returns
    the last eval row.

    Raises UsageError (checkpoint.CheckpointError among them) for what `prepare` refuses,
    checkpoint.CheckpointWriteError when a checkpoint cannot be written, and NonFiniteError
    when losses or parameters stop being finite. `env` replaces the config's UAVNavEnv (the
    tests train in a stub env). `devices`: how many devices the batch is split over
    (default all; uavjax.sharding).
    """
    return execute(prepare(config, [config.seed], [Path(run_dir)], resume, devices, env),
                   progress, env, devices)[0]


def train_group(config: TrainConfig, seeds: Sequence[int], group_dir: str | Path,
                resume: bool = False, progress: bool = True,
                env: envs.UAVNavEnv | None = None, devices: int | None = None) -> list[dict]:
    """Train one independent agent per seed of `seeds` in one process (their chunks and
    evaluations vmapped over a leading seed axis), each into the normal run directory
    `group_dir/seed<S>/`; `resume` continues every seed from the newest checkpoint that all
    of them hold. Returns each seed's last eval row; raises as `train`."""
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise UsageError(f"seeds must be distinct and at least one, got {seeds}")
    dirs = [seed_dir(group_dir, s) for s in seeds]
    return execute(prepare(config, seeds, dirs, resume, devices, env), progress, env,
                   devices)


def check_devices(devices: int | None, seeds: int, num_envs: int) -> None:
    """UsageError (one line) unless `seeds` x `num_envs` can be split over `devices`."""
    mesh = sharding.make_mesh(devices)
    if mesh is not None:
        sharding.split_axis(mesh, seeds, num_envs)


@dataclasses.dataclass(frozen=True)
class Run:
    """A run (one seed, or a group of seeds) checked by `prepare` and ready to `execute`."""

    config: TrainConfig
    seeds: list[int]
    run_dirs: list[Path]
    resume_step: int | None
    """The step it continues from (None: a new run)."""
    sources: list[Path] | None
    """The run each seed fine-tunes from (init_from), or None."""
    ended: tuple[int, ...] = ()
    """Seeds of a resumed group whose runs the stop rule ended: not trained again."""


def prepare(config: TrainConfig, seeds: Sequence[int], run_dirs: Sequence[Path],
            resume: bool, devices: int | None = None,
            env: envs.UAVNavEnv | None = None) -> Run:
    """Every check of a run before anything is compiled or written, each a one-line
    UsageError: the device split; for `resume`, that each run directory holds a checkpoint
    of this config (`checkpoint.check_resume`: only total_steps and keep_checkpoints may
    differ); for a new run, that no run directory holds a run yet and that init_from's
    runs can start these seeds (`checkpoint.check_learner_source`); that the config's env
    can be built (its MJCF, where `env` does not replace it)."""
    seeds, run_dirs = [int(s) for s in seeds], [Path(d) for d in run_dirs]
    check_devices(devices, len(seeds), config.num_envs)
    mesh = sharding.make_mesh(devices)
    if (config.stop_success is not None and len(seeds) > 1 and mesh is not None
            and config.num_envs % mesh.size):  # a group that loses seeds splits its envs
        raise UsageError(f"--stop-success in a group over {mesh.size} devices needs "
                         f"--num-envs a multiple of {mesh.size} (the group loses seeds as "
                         "they stop)")
    resume_step, sources = None, None
    ended_by_rule: tuple[int, ...] = ()
    if resume:
        for s, run_dir in zip(seeds, run_dirs):
            checkpoint.check_resume(run_dir, dataclasses.replace(config, seed=s))
        ended_by_rule = tuple(
            s for s, d in zip(seeds, run_dirs) if ended(d) and is_target_stop(stopped(d))
            and checkpoint.read_config(d).stop_success == config.stop_success
            and checkpoint.read_config(d).stop_evals == config.stop_evals)
        going = [d for s, d in zip(seeds, run_dirs) if s not in ended_by_rule]
        resume_step = checkpoint.common_step(going) if going else None
    else:
        for run_dir in run_dirs:
            if checkpoint.latest_step(run_dir) is not None:
                raise checkpoint.CheckpointError(
                    f"{run_dir} already holds a run; continue it with --resume or choose "
                    "another --run-dir")
        if config.init_from:
            sources = learner_source_runs(config.init_from, seeds)
            for run in sources:
                checkpoint.check_learner_source(run, config)
    if env is None and config.env.xml_path:  # a missing or malformed MJCF: one line, now
        scene.load_model(config.env.xml_path)
    return Run(config, seeds, run_dirs, resume_step, sources, ended_by_rule)


def execute(run: Run, progress: bool = True, env: envs.UAVNavEnv | None = None,
            devices: int | None = None) -> list[dict]:
    """Train a prepared run to its end; each seed's last eval row (of a seed whose run had
    ended, `Run.ended`, the last row of its log)."""
    if not run.ended:
        return _execute(run, progress, env, devices)
    going = [k for k, s in enumerate(run.seeds) if s not in run.ended]
    rows = dict(zip(going, _execute(dataclasses.replace(
        run, seeds=[run.seeds[k] for k in going], run_dirs=[run.run_dirs[k] for k in going],
        ended=()), progress, env, devices) if going else []))
    return [rows[k] if k in rows else last_progress_row(d) for k, d in enumerate(run.run_dirs)]


def _execute(run: Run, progress: bool, env: envs.UAVNavEnv | None,
             devices: int | None) -> list[dict]:
    """`execute` of the seeds that train.

    With a schedule, each chunk trains in the stage that holds its first step (the stage's
    targets and learning start, `Trainer._stage`; its fresh replay buffer at its first
    chunk). With
    `stop_success`, a seed whose evaluation has held it `stop_evals` times in a row ends
    there (the checkpoint of that step its last, `stopped` in its progress.csv) and leaves
    the group's state; the others go on."""
    cfg, seeds, run_dirs, resume_step = run.config, run.seeds, run.run_dirs, run.resume_step
    resume = resume_step is not None
    configs = [dataclasses.replace(cfg, seed=s) for s in seeds]
    for run_dir in run_dirs:
        try:
            run_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise checkpoint.CheckpointError(f"run directory {run_dir} is unusable "
                                             f"({err.strerror})") from None
    trainer = shared_trainer(cfg, env, devices)
    ts = trainer.init(seeds)
    eval_keys = trainer.eval_keys(seeds)
    if run.sources:
        ts = sharding.place_state(trainer.mesh, _init_learners(run.sources, seeds, ts))
    if resume:
        note = lambda line: print(f"note: {line}", file=sys.stderr)  # noqa: E731
        states = []
        for k, run_dir in enumerate(run_dirs):
            checkpoint.discard_after(run_dir, resume_step)  # a seed saved past the others
            states.append(checkpoint.restore_state(run_dir, seed_state(ts, k), report=note,
                                                   step=resume_step)[1])
        ts = sharding.place_state(trainer.mesh, stack_states(states))
    start_chunk = (resume_step or 0) // cfg.steps_per_chunk
    logs = []
    for c, run_dir in zip(configs, run_dirs):
        checkpoint.write_config_json(run_dir, c)
        logs.append(RunLog(run_dir, resume_step=resume_step))

    # (return, success) of each seed's latest episodes, for the moving averages; its
    # evaluations' success, for the stop rule.
    olds = [read_episodes(d) for d in run_dirs]
    episodes = [len(old["step"]) for old in olds]
    recent = [collections.deque(zip(old["return"], old["success"]), maxlen=WINDOW)
              for old in olds]
    held = [progress_column(d, "eval_success")[1:] if resume else [] for d in run_dirs]
    last = [last_progress_row(d) if resume else {} for d in run_dirs]
    start = time.time() - last[0].get("wall_s", 0.0)  # wall clock goes on across resumes
    done: dict[int, dict] = {}  # seeds that stopped: their last rows
    live = list(range(len(seeds)))  # the seeds still in `ts`, by their index in `seeds`

    def evaluate(step: int, extras: list[dict], final: bool) -> list[dict]:
        stats = sharding.fetch(trainer.evaluate(ts.params.actor, eval_keys))
        rows = []
        for j, k in enumerate(live):
            ev = evaluation.summarise(seed_state(stats, j), trainer.env.dt,
                                      trainer.env.num_targets)
            if step > 0:  # the rule counts the evaluations of trained policies
                held[k].append(ev["success"])
            row = {"step": step, "wall_s": round(time.time() - start, 1),
                   "episodes": episodes[k],
                   "train_return_ma": _mean([r for r, _ in recent[k]]),
                   "train_success_ma": _mean([s for _, s in recent[k]]),
                   **{f"eval_{key}": v for key, v in ev.items()}, **extras[j],
                   "stopped": stop_reason(cfg, held[k], final)}
            logs[k].progress(row)
            rows.append(row)
        return rows

    if not resume:  # the untrained policies; the learner columns start empty
        last = evaluate(0, [dict.fromkeys(LEARNER_COLUMNS, float("nan"))] * len(seeds), False)
    bar = tqdm(total=cfg.num_chunks * cfg.steps_per_chunk, initial=start_chunk *
               cfg.steps_per_chunk, unit="step", disable=not progress, dynamic_ncols=True)
    try:
        for chunk in range(start_chunk, cfg.num_chunks):
            if STOP.is_set():
                raise Stopped
            tic = time.time()
            first_step = chunk * cfg.steps_per_chunk
            step = first_step + cfg.steps_per_chunk
            i = cfg.stage_at(first_step)
            if (i is not None and cfg.schedule[i].fresh_buffer and first_step > 0
                    and cfg.stage_at(first_step - cfg.steps_per_chunk) != i):
                ts = trainer.fresh_buffers(ts)  # the stage's first chunk
            ts, out = trainer.chunk(ts)
            out = sharding.fetch(out)
            bad = [seeds[k] for k, ok in zip(live, out["finite"]) if not ok]
            if bad:
                where = ", ".join(f"step {checkpoint.latest_step(run_dirs[k])} in "
                                  f"{run_dirs[k]}" for k in live)
                raise NonFiniteError(
                    f"non-finite loss or parameters (seed {', '.join(map(str, bad))}) in the "
                    f"chunk ending at step {step}; nothing of it was saved (last checkpoint: "
                    f"{where})")
            for j, k in enumerate(live):
                rows = _episode_rows(out, j, first_step, cfg.num_envs)
                logs[k].episodes(rows)
                episodes[k] += len(rows)
                recent[k].extend((r[1], r[2]) for r in rows)
            sps = cfg.steps_per_chunk / (time.time() - tic)  # per seed
            bar.update(cfg.steps_per_chunk)
            bar.set_postfix(sps=f"{sps * len(live):,.0f}", episodes=sum(episodes),
                            success=_spread([_mean([s for _, s in recent[k]]) for k in live]),
                            eval=_spread([row.get("eval_success", float("nan"))
                                          for row in last]))
            final = chunk + 1 == cfg.num_chunks
            if (chunk + 1) % cfg.chunks_per_eval == 0 or final:
                extras = [{"steps_per_s": round(sps, 1), "updates": int(ts.updates[j]),
                           "env_nonfinite": int(np.sum(out["nonfinite"][:, j])),
                           **{key: float(out[key][j]) for key in LOSSES}}
                          for j in range(len(live))]
                SAVING.set()
                try:
                    last = evaluate(step, extras, final)
                    for j, k in enumerate(live):
                        state = seed_state(ts, j)
                        checkpoint.save(run_dirs[k], step, state, state.params.actor,
                                        configs[k], prune=False)
                    for k in live:  # every seed holds `step` now
                        checkpoint.prune_buffers(run_dirs[k], step)
                finally:
                    SAVING.clear()
                stopping = [j for j, row in enumerate(last) if is_target_stop(row["stopped"])]
                if stopping and not final:
                    for j in stopping:
                        done[live[j]] = last[j]
                    keep = [j for j in range(len(live)) if j not in stopping]
                    if not keep:
                        break
                    live = [live[j] for j in keep]
                    last = [last[j] for j in keep]
                    index = np.asarray(keep)
                    ts = sharding.place_state(trainer.mesh,
                                              jax.tree.map(lambda x: x[index], ts))
                    eval_keys = eval_keys[index]
    finally:
        bar.close()
        for log in logs:
            log.close()
    rows = done | dict(zip(live, last))
    return [rows[k] for k in range(len(seeds))]


TARGET_STOP = "success held"


def stop_reason(cfg: TrainConfig, successes: list[float], final: bool) -> str:
    """Why a run ends at this evaluation ("" where it goes on): its success held
    `stop_success` for the last `stop_evals` evaluations, or its total steps."""
    k, target = cfg.stop_evals, cfg.stop_success
    if target is not None and len(successes) >= k and min(successes[-k:]) >= target:
        return f"{TARGET_STOP} {target:g} for {k} evaluation{'s' if k > 1 else ''}"
    return "total steps" if final else ""


def ended(run_dir: str | Path) -> bool:
    """Whether a run has ended: its log's last row says why it stopped, and its latest
    checkpoint is that row's step (a group killed between two seeds' checkpoints has logged
    a step that some seeds do not hold)."""
    reason = stopped(run_dir)
    if not reason:
        return False
    return checkpoint.latest_step(run_dir) == int(last_progress_row(run_dir)["step"])


def is_target_stop(reason: str) -> bool:
    """Whether a progress row's `stopped` says that the stop rule ended the run."""
    return isinstance(reason, str) and reason.startswith(TARGET_STOP)


def learner_source_runs(init_from: str | Path, seeds: Sequence[int]) -> list[Path]:
    """The run each seed fine-tunes from: `init_from` (a run directory, or a shipped agent's
    name: uavjax.zoo), or of a group, the seed's seed<S>/."""
    try:
        source = zoo.resolve(init_from)
    except checkpoint.CheckpointError:  # prepare's check says what is missing
        source = Path(init_from)
    group = group_seeds(source)
    return [seed_dir(source, s) if s in group else source for s in seeds]


def _init_learners(sources: list[Path], seeds: list[int], ts: TrainingState) -> TrainingState:
    """`ts` with every seed's params and optimiser states from its source's checkpoint: of
    a run that the stop rule ended, its last; of the others the newest step that all of
    them hold (as `--resume` takes; a group killed between two seeds' checkpoints has a
    seed one step ahead)."""
    finished = [ended(run) and is_target_stop(stopped(run)) for run in sources]
    going = [run for run, f in zip(sources, finished) if not f]
    common = checkpoint.common_step(going) if going else None  # None: restore_learner says
    states = []                                                 # what is missing
    for k, (seed, run) in enumerate(zip(seeds, sources)):
        state = seed_state(ts, k)
        if zoo.is_shipped(run):  # an actor only: its critics and optimisers start afresh
            actor = checkpoint.restore_policy(run, state.params.actor)
            print(f"note: seed {seed} starts from the actor of the shipped {run.name} (its "
                  "critics and optimiser states from scratch)", file=sys.stderr)
            states.append(state.replace(params=state.params.replace(
                actor=actor, target_actor=actor)))
            continue
        step, learner = checkpoint.restore_learner(
            run, {"params": state.params, "opt": state.opt},
            step=None if finished[k] else common)
        print(f"note: seed {seed} starts from the learner of {run} at step {step}",
              file=sys.stderr)
        states.append(state.replace(**learner))
    return stack_states(states)


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else float("nan")


def _spread(values: list[float]) -> str:
    """A value, or over several seeds their mean and range: "0.42 [0.30-0.55]"."""
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{np.mean(values):.2f} [{np.min(values):.2f}-{np.max(values):.2f}]"
