"""Actor and critic networks in flax (docs/design.md, "Learners").

- LSTM actor: LSTM of 32 cells -> ReLU -> Dense(3) (TD3/DDPG, tanh by the caller) or
  Dense(6) (SAC: the parameters of brax's `NormalTanhDistribution`).
- MLP actor: 3 x 512 ReLU -> the same heads.
- Critic: MLP of (observation, action) -> one Q value per head; twin heads for TD3/SAC,
  one for DDPG. 2 x 512 beside the LSTM actors (authors' code), 3 x 512 beside the MLP ones;
  optionally a LayerNorm after each hidden layer (`critic_layer_norm`).

Every actor is called as `actor.apply(params, obs, carry) -> (out, carry)`; the carry of an
MLP actor is the empty tuple, so acting, replay and `load_policy` treat both nets alike.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

Carry = tuple  # (c, h) of an LSTM, or () for an MLP


def _mlp(x: jnp.ndarray, hidden: Sequence[int], layer_norm: bool = False) -> jnp.ndarray:
    for width in hidden:
        x = nn.Dense(width)(x)
        x = nn.relu(nn.LayerNorm()(x) if layer_norm else x)
    return x


class Actor(nn.Module):
    """Policy network; `out` raw outputs (3 for a deterministic head, 6 for tanh-Gaussian)."""

    net: str
    out: int
    scale: tuple[float, ...]
    lstm_size: int = 32
    hidden: Sequence[int] = (512, 512, 512)

    @nn.compact
    def __call__(self, obs: jnp.ndarray, carry: Carry) -> tuple[jnp.ndarray, Carry]:
        x = obs * jnp.asarray(self.scale, obs.dtype)
        if self.net == "lstm":
            carry, x = nn.OptimizedLSTMCell(self.lstm_size)(carry, x)
            x = nn.relu(x)
        else:
            x = _mlp(x, self.hidden)
        return nn.Dense(self.out)(x), carry

    def initial_carry(self, batch_shape: tuple[int, ...] = ()) -> Carry:
        """The zero carry for `batch_shape` episodes (the empty tuple for an MLP)."""
        if self.net != "lstm":
            return ()
        zeros = jnp.zeros(batch_shape + (self.lstm_size,))
        return (zeros, zeros)


class Critic(nn.Module):
    """`heads` independent MLP Q functions; returns (..., heads)."""

    heads: int
    scale: tuple[float, ...]
    hidden: Sequence[int] = (512, 512)
    layer_norm: bool = False  # after each hidden Dense, before its ReLU

    @nn.compact
    def __call__(self, obs: jnp.ndarray, action: jnp.ndarray) -> jnp.ndarray:
        x = jnp.concatenate([obs * jnp.asarray(self.scale, obs.dtype), action], axis=-1)
        qs = [nn.Dense(1)(_mlp(x, self.hidden, self.layer_norm))[..., 0]
              for _ in range(self.heads)]
        return jnp.stack(qs, axis=-1)


def reset_carry(carry: Carry, reset: jnp.ndarray) -> Carry:
    """Zero the carry where `reset` (shape: the carry's batch shape) is true."""
    return jax.tree.map(
        lambda c: jnp.where(jnp.reshape(reset, reset.shape + (1,)), 0.0, c), carry)
