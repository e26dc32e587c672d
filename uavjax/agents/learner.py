"""TD3, SAC and DDPG updates over replayed sequences (docs/design.md, "Learners").

- td3: twin critics, clipped double-Q target, target policy smoothing, actor and target
  updates every `policy_delay` critic updates, deterministic tanh actor trained on Q1
  (only the first critic head is computed for its loss).
- sac: twin critics, tanh-Gaussian actor (brax's `NormalTanhDistribution`), automatic
  entropy temperature towards `target_entropy`, target critic only.
- ddpg: one critic, target actor and critic, deterministic tanh actor.

Losses are averaged over the L steps after the burn-in of every sampled sequence. Targets
are n-step returns (`n_step`; 1 = the one-step target, `nstep_targets`). Terminal steps
(arrival, collision) do not bootstrap; truncated ones (time limit) do, from the true final
observation.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import optax
from brax.training.distribution import NormalTanhDistribution
from flax import struct

from uavjax.agents.config import TrainConfig
from uavjax.agents.networks import Actor, Carry, Critic
from uavjax.agents.replay import Transition, unroll
from uavjax.envs import observation
from uavjax.envs.config import EnvConfig

Params = Any


@struct.dataclass
class AgentParams:
    actor: Params
    critic: Params
    target_actor: Params
    target_critic: Params
    log_alpha: jnp.ndarray


@struct.dataclass
class AgentOptState:
    actor: optax.OptState
    critic: optax.OptState
    alpha: optax.OptState


@dataclasses.dataclass(frozen=True)
class Agent:
    """The networks of one algorithm and its pure act/update functions."""

    config: TrainConfig
    actor: Actor
    critic: Critic
    obs_size: int
    action_size: int = 3

    @property
    def stochastic(self) -> bool:
        return self.config.algo == "sac"

    @property
    def distribution(self) -> NormalTanhDistribution:
        return NormalTanhDistribution(event_size=self.action_size)

    def initial_carry(self, batch_shape: tuple[int, ...] = ()) -> Carry:
        return self.actor.initial_carry(batch_shape)

    # Initialisation -----------------------------------------------------------------------
    def init(self, key: jax.Array) -> tuple[AgentParams, AgentOptState]:
        k_actor, k_critic = jax.random.split(key)
        obs = jnp.zeros((self.obs_size,))
        actor = self.actor.init(k_actor, obs, self.initial_carry())
        critic = self.critic.init(k_critic, obs, jnp.zeros((self.action_size,)))
        params = AgentParams(actor=actor, critic=critic, target_actor=actor,
                             target_critic=critic,
                             log_alpha=jnp.log(jnp.asarray(self.config.init_alpha)))
        opt = AgentOptState(actor=self._actor_opt.init(actor),
                            critic=self._critic_opt.init(critic),
                            alpha=self._alpha_opt.init(params.log_alpha))
        return params, opt

    @property
    def _actor_opt(self) -> optax.GradientTransformation:
        return optax.adam(self.config.actor_lr)

    @property
    def _critic_opt(self) -> optax.GradientTransformation:
        return optax.adam(self.config.critic_lr)

    @property
    def _alpha_opt(self) -> optax.GradientTransformation:
        return optax.adam(self.config.alpha_lr)

    # Acting -------------------------------------------------------------------------------
    def act(self, actor_params: Params, obs: jnp.ndarray, carry: Carry, key: jax.Array,
            explore: bool) -> tuple[jnp.ndarray, Carry]:
        """Action in [-1, 1]^3 and the next carry; `explore` adds the algorithm's noise
        (SAC samples its Gaussian, TD3 and DDPG add Gaussian noise of `noise_std`)."""
        if self.config.memoryless:
            carry = self.initial_carry(obs.shape[:-1])
        out, carry = self.actor.apply(actor_params, obs, carry)
        if self.stochastic:
            dist = self.distribution
            action = dist.sample(out, key) if explore else dist.mode(out)
        else:
            action = jnp.tanh(out)
            if explore:
                noise = self.noise_std(action.shape[:-1]) * jax.random.normal(key, action.shape)
                action = jnp.clip(action + noise, -1.0, 1.0)
        return action, carry

    def noise_std(self, envs: tuple[int, ...]) -> jnp.ndarray:
        """td3/ddpg: the exploration noise std of each of `envs` (shape envs + (1,)): all at
        `expl_noise`, or spread evenly from it to `expl_noise_max` over the flattened envs."""
        cfg = self.config
        if cfg.expl_noise_max is None:
            return jnp.full(envs + (1,), cfg.expl_noise)
        return jnp.linspace(cfg.expl_noise, cfg.expl_noise_max,
                            math.prod(envs)).reshape(envs + (1,))

    # Learning -----------------------------------------------------------------------------
    def _unroll(self, actor_params: Params, seq: Transition):
        cfg = self.config
        return unroll(self.actor.apply, actor_params, seq, cfg.burn_in, cfg.memoryless,
                      cfg.net == "lstm")

    def update(self, params: AgentParams, opt: AgentOptState, seq: Transition,
               key: jax.Array, step: jnp.ndarray):
        """One critic update and, every `policy_delay` steps (td3), an actor + target update.

        `seq` holds (B, burn-in + L + n_step - 1) steps. Returns new params, optimiser state
        and metrics. (The training loop calls `critic_step` and `actor_step` itself, so that
        the delay stays a real branch under its seed axis' vmap.)
        """
        k_critic, k_actor = jax.random.split(key)
        params, opt, metrics = self.critic_step(params, opt, seq, k_critic)
        (params, opt), actor_loss = jax.lax.cond(
            self.actor_due(step), lambda a: self.actor_step(*a, seq, k_actor),
            lambda a: (a, jnp.zeros(())), (params, opt))
        return params, opt, {**metrics, "actor_loss": actor_loss,
                             "alpha": jnp.exp(params.log_alpha)}

    @property
    def policy_delay(self) -> int:
        """Critic updates per actor and target update (TD3's delay; 1 for SAC and DDPG)."""
        return self.config.policy_delay if self.config.algo == "td3" else 1

    def actor_due(self, step: jnp.ndarray) -> jnp.ndarray:
        """Whether critic update number `step` is followed by an actor and target update."""
        return step % self.policy_delay == 0

    def critic_step(self, params: AgentParams, opt: AgentOptState, seq: Transition,
                    key: jax.Array):
        """One critic update; returns params, optimiser state, {critic_loss, q}."""
        (critic_loss, q), grads = jax.value_and_grad(self._critic_loss, has_aux=True)(
            params.critic, params, seq, key)
        updates, critic_opt = self._critic_opt.update(grads, opt.critic)
        params = params.replace(critic=optax.apply_updates(params.critic, updates))
        return params, opt.replace(critic=critic_opt), {"critic_loss": critic_loss, "q": q}

    def actor_step(self, params: AgentParams, opt: AgentOptState, seq: Transition,
                   key: jax.Array):
        """One actor update (and SAC's temperature), then the target networks' step;
        returns (params, optimiser state), actor loss."""
        cfg = self.config
        (actor_loss, log_prob), grads = jax.value_and_grad(self._actor_loss, has_aux=True)(
            params.actor, params, seq, key)
        updates, actor_opt = self._actor_opt.update(grads, opt.actor)
        actor = optax.apply_updates(params.actor, updates)
        log_alpha, alpha_opt = params.log_alpha, opt.alpha
        if self.stochastic:  # automatic entropy temperature (SAC)
            alpha_grad = jax.grad(
                lambda la: -jnp.mean(la * (log_prob + cfg.target_entropy)))(log_alpha)
            updates, alpha_opt = self._alpha_opt.update(alpha_grad, opt.alpha)
            log_alpha = optax.apply_updates(log_alpha, updates)
        target_critic = optax.incremental_update(params.critic, params.target_critic, cfg.tau)
        target_actor = (params.target_actor if self.stochastic else
                        optax.incremental_update(actor, params.target_actor, cfg.tau))
        params = params.replace(actor=actor, log_alpha=log_alpha, target_actor=target_actor,
                                target_critic=target_critic)
        return (params, opt.replace(actor=actor_opt, alpha=alpha_opt)), actor_loss

    def _train_steps(self, seq: Transition) -> Transition:
        """The L steps of a sampled sequence that carry a loss (after the burn-in)."""
        cfg = self.config
        return jax.tree.map(lambda x: x[:, cfg.burn_in:cfg.burn_in + cfg.seq_len], seq)

    def _critic_loss(self, critic_params, params: AgentParams, seq, key):
        cfg = self.config
        train = self._train_steps(seq)
        ret, discount, offset = nstep_targets(seq, cfg.burn_in, cfg.seq_len, cfg.n_step,
                                              cfg.gamma)
        after = jax.tree.map(lambda x: x[:, cfg.burn_in:], seq)  # L + n - 1 steps
        # The observation each step's target bootstraps from: next_obs of the window's last.
        next_obs = jnp.take_along_axis(after.next_obs, offset[..., None], axis=1)
        actor = params.actor if self.stochastic else params.target_actor
        if cfg.net == "lstm":  # the actor's output there needs the episode's history
            _, next_out = self._unroll(actor, seq)
            next_out = jnp.take_along_axis(next_out, offset[..., None], axis=1)
        else:
            next_out, _ = self.actor.apply(actor, next_obs, ())
        if self.stochastic:
            dist = self.distribution
            raw = dist.sample_no_postprocessing(next_out, key)
            next_action = dist.postprocess(raw)
            entropy_term = -jnp.exp(params.log_alpha) * dist.log_prob(next_out, raw)
        else:
            next_action = jnp.tanh(next_out)
            if cfg.algo == "td3":  # target policy smoothing
                noise = jnp.clip(cfg.policy_noise * jax.random.normal(key, next_action.shape),
                                 -cfg.noise_clip, cfg.noise_clip)
                next_action = jnp.clip(next_action + noise, -1.0, 1.0)
            entropy_term = 0.0
        next_q = jnp.min(self.critic.apply(params.target_critic, next_obs, next_action),
                         axis=-1)
        target = jax.lax.stop_gradient(ret + discount * (next_q + entropy_term))
        q = self.critic.apply(critic_params, train.obs, train.action)
        loss = jnp.mean(jnp.sum(jnp.square(q - target[..., None]), axis=-1))
        return loss, jnp.mean(q)

    def _actor_loss(self, actor_params, params: AgentParams, seq, key):
        train = self._train_steps(seq)
        if self.config.net == "lstm":
            out, _ = self._unroll(actor_params, seq)
            out = out[:, :self.config.seq_len]
        else:
            out, _ = self.actor.apply(actor_params, train.obs, ())
        if self.stochastic:
            dist = self.distribution
            raw = dist.sample_no_postprocessing(out, key)
            log_prob = dist.log_prob(out, raw)
            q = jnp.min(self.critic.apply(params.critic, train.obs, dist.postprocess(raw)),
                        axis=-1)
            alpha = jnp.exp(jax.lax.stop_gradient(params.log_alpha))
            return jnp.mean(alpha * log_prob - q), jax.lax.stop_gradient(log_prob)
        q = self.critic.apply(params.critic, train.obs, jnp.tanh(out), first=1)[..., 0]
        return -jnp.mean(q) + self.saturation_penalty(out), jnp.zeros(())

    def saturation_penalty(self, out: jnp.ndarray) -> jnp.ndarray:
        """td3/ddpg with `preact_bound` b: mean over the batch of the squared excess of the
        pre-tanh outputs beyond +-b, summed over the 3 commands (0 without the option)."""
        bound = self.config.preact_bound
        if bound is None:
            return jnp.zeros(())
        excess = jnp.maximum(jnp.abs(out) - bound, 0.0)
        return jnp.mean(jnp.sum(jnp.square(excess), axis=-1))


def nstep_targets(seq: Transition, burn_in: int, seq_len: int, n: int, gamma: float):
    """n-step returns of the L = `seq_len` steps after the burn-in of `seq` ((B, burn_in + L
    + n - 1) steps): (return, discount, offset), each (B, L).

    Step i's target is return + discount * V(next_obs[i + offset]): the rewards of steps
    i .. i + offset discounted, where offset < n is the first step at or after i that ends
    its episode (a termination, or the next step starting a new episode: a truncation), else
    n - 1. discount is gamma ** (offset + 1), and 0 after a termination. n = 1 is the
    one-step target r + gamma * (1 - terminal) * V(next_obs).
    """
    ret = jnp.zeros(seq.reward.shape[:1] + (seq_len,))
    discount = jnp.ones_like(ret)
    alive = jnp.ones_like(ret)
    boot = jnp.zeros_like(ret)
    offset = jnp.zeros(ret.shape, jnp.int32)
    for k in range(n):
        at = slice(burn_in + k, burn_in + k + seq_len)
        terminal = seq.terminal[:, at]
        ret = ret + alive * discount * seq.reward[:, at]
        discount = discount * gamma
        if k < n - 1:
            nxt = slice(burn_in + k + 1, burn_in + k + 1 + seq_len)
            end = jnp.maximum(terminal, seq.first[:, nxt])
        else:
            end = jnp.ones_like(terminal)
        ends_here = alive * end
        boot = boot + ends_here * discount * (1.0 - terminal)
        offset = offset + (k * ends_here).astype(jnp.int32)
        alive = alive * (1.0 - end)
    return ret, boot, offset + jnp.arange(seq_len)


def make_agent(config: TrainConfig, env_config: EnvConfig | None = None) -> Agent:
    """The agent of a `TrainConfig` for an env of `env_config` (default: the
    config's own `env`)."""
    cfg = config
    env_config = env_config or cfg.env
    scale = observation.scale(env_config)
    width = cfg.mlp_hidden
    actor = Actor(net=cfg.net, out=6 if cfg.algo == "sac" else 3, scale=scale,
                  lstm_size=cfg.lstm_size, hidden=(width,) * 3, matmul_dtype=cfg.matmul_dtype)
    critic = Critic(heads=1 if cfg.algo == "ddpg" else 2, scale=scale,
                    hidden=(width,) * (2 if cfg.net == "lstm" else 3),
                    matmul_dtype=cfg.matmul_dtype)
    return Agent(config=cfg, actor=actor, critic=critic,
                 obs_size=observation.size(env_config))
