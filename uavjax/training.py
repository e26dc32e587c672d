"""The training loop: one TrainingState, env steps and gradient steps in one jitted scan.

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
import dataclasses
import functools
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from tqdm import tqdm

import uavjax.envs as envs
from uavjax import checkpoint, evaluation
from uavjax.agents.config import TrainConfig
from uavjax.agents.learner import Agent, AgentOptState, AgentParams, make_agent
from uavjax.agents.networks import Carry, reset_carry
from uavjax.agents.replay import Transition, make_buffer
from uavjax.runlog import WINDOW, RunLog, last_progress_row, read_episodes

# Learner metrics, averaged over a chunk's updates.
LOSSES = ("critic_loss", "actor_loss", "q", "alpha")
# progress.csv columns after the evaluation's: the chunk's throughput and learner metrics.
LEARNER_COLUMNS = ("steps_per_s", "updates", "env_nonfinite") + LOSSES


class NonFiniteError(RuntimeError):
    """Non-finite losses or parameters: training stops instead of training on NaN."""


@struct.dataclass
class TrainingState:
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

    def __post_init__(self):
        cfg = self.config
        self.train_env = envs.wrap_for_training(self.env)
        self.buffer = make_buffer(cfg.num_envs, cfg.buffer_size, cfg.batch_size // cfg.seq_len,
                                  cfg.sample_length)
        self.chunk = jax.jit(self._chunk, donate_argnums=0)
        self._init_jit = jax.jit(self._init)
        self.evaluate = jax.jit(evaluation.make_rollout(
            self.env, evaluation.on_obs(self.policy), self.agent.initial_carry, cfg.eval_episodes))

    def policy(self, actor_params, obs, carry):
        """Deterministic action (the evaluation policy)."""
        return self.agent.act(actor_params, obs, carry, jax.random.PRNGKey(0), explore=False)

    def init(self, seed: int | None = None) -> TrainingState:
        """The state before the first step of seed `seed` (default the config's); jitted
        (eager MJX is slow), the seed a traced argument."""
        return self._init_jit(jax.random.PRNGKey(self.config.seed if seed is None else seed))

    def eval_key(self, seed: int | None = None) -> jax.Array:
        """The fixed evaluation episode set of a seed, the same at every evaluation (and for
        every algorithm)."""
        return jax.random.fold_in(jax.random.PRNGKey(self.config.seed if seed is None
                                                     else seed), 0x5EED)

    def _init(self, key: jax.Array) -> TrainingState:
        cfg = self.config
        k_agent, k_env, rng = jax.random.split(key, 3)
        params, opt = self.agent.init(k_agent)
        env_state = self.train_env.reset(jax.random.split(k_env, cfg.num_envs))
        carry = self.agent.initial_carry((cfg.num_envs,))
        first = jnp.ones((cfg.num_envs,))
        example = Transition(obs=env_state.obs[0], action=jnp.zeros(3), reward=jnp.zeros(()),
                             terminal=jnp.zeros(()), next_obs=env_state.obs[0],
                             first=jnp.zeros(()),
                             carry=jax.tree.map(lambda c: c[0], carry))
        ts = TrainingState(params=params, opt=opt, env_state=env_state, carry=carry,
                           first=first, buffer=self.buffer.init(example), rng=rng,
                           env_steps=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32),
                           ep_return=jnp.zeros((cfg.num_envs,)))
        # Distinct buffers for every leaf (targets start equal to the online nets), since
        # the chunk donates the whole state.
        return jax.tree.map(lambda x: jnp.array(x, copy=True), ts)

    # One jitted chunk ----------------------------------------------------------------------
    def _chunk(self, ts: TrainingState):
        ts, out = jax.lax.scan(self._iteration, ts, None, length=self.config.chunk_steps)
        learned = out.pop("learned")
        weight = learned / jnp.maximum(learned.sum(), 1.0)
        losses = {k: jnp.sum(out.pop(k) * weight) for k in LOSSES}
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in
                                    jax.tree.leaves((losses, ts.params))]))
        return ts, {**out, **losses, "finite": finite, "learned": learned.sum()}

    def _iteration(self, ts: TrainingState, _):
        cfg, agent = self.config, self.agent
        rng, k_act, k_rand, k_learn = jax.random.split(ts.rng, 4)
        warmup = ts.env_steps * cfg.num_envs < cfg.learning_starts
        action, carry = agent.act(ts.params.actor, ts.env_state.obs, ts.carry, k_act,
                                  explore=True)
        uniform = jax.random.uniform(k_rand, action.shape, minval=-1.0, maxval=1.0)
        action = jnp.where(warmup, uniform, action)
        state = self.train_env.step(ts.env_state, action)
        done = state.done
        transition = Transition(
            obs=ts.env_state.obs, action=action, reward=state.reward,
            terminal=done * (1.0 - state.info["truncation"]),
            next_obs=state.info["final_obs"], first=ts.first, carry=ts.carry)
        buffer = self.buffer.add(ts.buffer, jax.tree.map(lambda x: x[:, None], transition))
        ep_return = ts.ep_return + state.reward
        episode = {"done": done, "return": ep_return, "success": state.metrics["success"],
                   "collision": state.metrics["collision"], "length": state.info["steps"],
                   "nonfinite": jnp.sum(state.metrics["nonfinite"])}

        learn = ~warmup & self.buffer.can_sample(buffer) & (cfg.updates_per_step > 0)
        params, opt, updates, metrics = jax.lax.cond(
            learn, self._learn, self._no_learn, ts.params, ts.opt, buffer, k_learn, ts.updates)
        ts = ts.replace(params=params, opt=opt, env_state=state,
                        carry=reset_carry(carry, done > 0), first=done, buffer=buffer,
                        rng=rng, env_steps=ts.env_steps + 1, updates=updates,
                        ep_return=jnp.where(done > 0, 0.0, ep_return))
        return ts, {**episode, **metrics, "learned": learn.astype(jnp.float32)}

    def _learn(self, params, opt, buffer, key, updates):
        def one(carry, k):
            params, opt, updates = carry
            k_sample, k_update = jax.random.split(k)
            seq = self.buffer.sample(buffer, k_sample).experience
            params, opt, m = self.agent.update(params, opt, seq, k_update, updates)
            return (params, opt, updates + 1), m

        keys = jax.random.split(key, self.config.updates_per_step)
        (params, opt, updates), m = jax.lax.scan(one, (params, opt, updates), keys)
        return params, opt, updates, jax.tree.map(jnp.mean, m)

    def _no_learn(self, params, opt, buffer, key, updates):
        metrics = {**dict.fromkeys(LOSSES, jnp.zeros(())), "alpha": jnp.exp(params.log_alpha)}
        return params, opt, updates, metrics


def make_trainer(config: TrainConfig, env: envs.UAVNavEnv | None = None) -> Trainer:
    """Trainer of a resolved config, in `env` (default: the UAVNavEnv of `config.env`)."""
    env = env if env is not None else envs.UAVNavEnv(config.env)
    return Trainer(config=config, env=env, agent=make_agent(config, env.config))


@functools.lru_cache(maxsize=8)
def _trainer(config: TrainConfig, env: envs.UAVNavEnv | None) -> Trainer:
    """The trainers of `train`, kept by config less its seed, length and evaluation period
    (the trainer takes the seed as an argument; the others are the Python loop's): runs of
    one shape in one process (a resume, other seeds, the tests) compile once."""
    return make_trainer(config, env)


def _episode_rows(out: dict, first_step: int, num_envs: int) -> list[tuple]:
    """(step, return, success, collision, length) of the episodes finished in a chunk."""
    done = np.asarray(out["done"]) > 0
    rows = []
    for t, e in zip(*np.nonzero(done)):
        step = first_step + (int(t) + 1) * num_envs
        rows.append((step, float(out["return"][t, e]), int(out["success"][t, e]),
                     int(out["collision"][t, e]), int(out["length"][t, e])))
    return rows


def train(config: TrainConfig, run_dir: str | Path, resume: bool = False,
          progress: bool = True, env: envs.UAVNavEnv | None = None) -> dict:
    """Train (or, with `resume`, continue) the run in `run_dir`; returns the last eval row.

    Raises checkpoint.CheckpointError for a missing/mismatched checkpoint or an unusable
    run directory, checkpoint.CheckpointWriteError when a checkpoint cannot be written,
    and NonFiniteError when losses or parameters stop being finite. `env` replaces the
    config's UAVNavEnv (the tests train in a stub env).
    """
    cfg = config.resolve()
    run_dir = Path(run_dir)
    if resume:
        checkpoint.check_compatible(checkpoint.read_config(run_dir), cfg, run_dir)
    elif checkpoint.latest_step(run_dir) is not None:
        raise checkpoint.CheckpointError(
            f"{run_dir} already holds a run; continue it with --resume {run_dir} or choose "
            "another --run-dir")
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise checkpoint.CheckpointError(f"run directory {run_dir} is unusable "
                                         f"({err.strerror})") from None
    trainer = _trainer(dataclasses.replace(cfg, seed=0, total_steps=1, eval_every=1), env)
    ts = trainer.init(cfg.seed)
    eval_key = trainer.eval_key(cfg.seed)
    resume_step = None
    if resume:
        resume_step, ts = checkpoint.restore_state(
            run_dir, ts, report=lambda line: print(f"note: {line}", file=sys.stderr))
    start_chunk = (resume_step or 0) // cfg.steps_per_chunk
    checkpoint.write_config_json(run_dir, cfg)
    log = RunLog(run_dir, resume_step=resume_step)

    # (return, success) of the latest episodes, for the moving averages.
    old = read_episodes(run_dir)
    episodes = len(old["step"])
    recent = collections.deque(zip(old["return"], old["success"]), maxlen=WINDOW)
    last_eval = last_progress_row(run_dir) if resume else {}
    start = time.time() - last_eval.get("wall_s", 0.0)  # wall clock goes on across resumes

    def evaluate(step: int, extra: dict) -> dict:
        stats = trainer.evaluate(ts.params.actor, eval_key)
        ev = evaluation.summarise(stats, trainer.env.dt, trainer.env.num_targets)
        row = {"step": step, "wall_s": round(time.time() - start, 1), "episodes": episodes,
               "train_return_ma": _mean([r for r, _ in recent]),
               "train_success_ma": _mean([s for _, s in recent]),
               **{f"eval_{k}": v for k, v in ev.items()}, **extra}
        log.progress(row)
        return row

    if not resume:  # the untrained policy; the learner columns start empty
        last_eval = evaluate(0, dict.fromkeys(LEARNER_COLUMNS, float("nan")))
    bar = tqdm(total=cfg.num_chunks * cfg.steps_per_chunk, initial=start_chunk *
               cfg.steps_per_chunk, unit="step", disable=not progress, dynamic_ncols=True)
    try:
        for chunk in range(start_chunk, cfg.num_chunks):
            tic = time.time()
            ts, out = trainer.chunk(ts)
            out = jax.device_get(out)
            first_step = chunk * cfg.steps_per_chunk
            step = first_step + cfg.steps_per_chunk
            if not out["finite"]:
                last = checkpoint.latest_step(run_dir)
                raise NonFiniteError(
                    f"non-finite loss or parameters in the chunk ending at step {step}; "
                    f"nothing of it was saved (last checkpoint: step {last} in {run_dir})")
            rows = _episode_rows(out, first_step, cfg.num_envs)
            log.episodes(rows)
            episodes += len(rows)
            recent.extend((r[1], r[2]) for r in rows)
            sps = cfg.steps_per_chunk / (time.time() - tic)
            bar.update(cfg.steps_per_chunk)
            bar.set_postfix(sps=f"{sps:,.0f}", episodes=episodes,
                            success=f"{_mean([s for _, s in recent]):.2f}",
                            eval=f"{last_eval.get('eval_success', float('nan')):.2f}")
            if (chunk + 1) % cfg.chunks_per_eval == 0 or chunk + 1 == cfg.num_chunks:
                extra = {"steps_per_s": round(sps, 1), "updates": int(ts.updates),
                         "env_nonfinite": int(np.sum(out["nonfinite"])),
                         **{k: float(out[k]) for k in LOSSES}}
                last_eval = evaluate(step, extra)
                checkpoint.save(run_dir, step, ts, ts.params.actor, cfg)
    finally:
        bar.close()
        log.close()
    return last_eval


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else float("nan")
