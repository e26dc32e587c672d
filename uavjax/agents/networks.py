"""Actor and critic networks in flax (docs/design.md, "Learners").

- LSTM actor: LSTM of 32 cells -> ReLU -> Dense(3) (TD3/DDPG, tanh by the caller) or
  Dense(6) (SAC: the parameters of brax's `NormalTanhDistribution`).
- MLP actor: 3 x 512 ReLU -> the same heads.
- Critic: MLP of (observation, action) -> one Q value per head; twin heads for TD3/SAC,
  one for DDPG. 2 x 512 beside the LSTM actors (authors' code), 3 x 512 beside the MLP ones.
- `matmul_dtype="bfloat16"`: the hidden layers' matmuls (the 512-wide ones, nearly all of
  an update's FLOPs) take bfloat16 operands and accumulate and return float32, forward and
  backward (`mixed_matmul`); parameters, biases, activations, the LSTM and the output heads
  stay float32. On an AVX-512-BF16 / AMX CPU, XLA runs such a matmul about 3 times faster than
  a float32 one (BENCHMARKS.md); one with a bfloat16 result runs no faster than float32.

Every actor is called as `actor.apply(params, obs, carry) -> (out, carry)`; the carry of an
MLP actor is the empty tuple, so acting, replay and `load_policy` treat both nets alike.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from uavjax.agents.config import MATMUL_DTYPES
from uavjax.errors import UsageError

Carry = tuple  # (c, h) of an LSTM, or () for an MLP


@jax.custom_vjp
def mixed_matmul(x: jnp.ndarray, w: jnp.ndarray) -> jnp.ndarray:
    """x (..., k) @ w (k, n) with bfloat16 operands, accumulated and returned in float32; its
    two backward matmuls likewise (the gradients are float32)."""
    return _mixed_fwd(x, w)[0]


def _bf16_dot(a: jnp.ndarray, b: jnp.ndarray, a_axis, b_axis) -> jnp.ndarray:
    """Contract a's axes `a_axis` with b's `b_axis` (bfloat16 in, float32 out)."""
    a_axes = (a_axis,) if isinstance(a_axis, int) else tuple(a_axis)
    b_axes = (b_axis,) if isinstance(b_axis, int) else tuple(b_axis)
    return jax.lax.dot_general(a, b, ((a_axes, b_axes), ((), ())),
                               preferred_element_type=jnp.float32)


def _mixed_fwd(x, w):
    x16, w16 = x.astype(jnp.bfloat16), w.astype(jnp.bfloat16)
    return _bf16_dot(x16, w16, x.ndim - 1, 0), (x16, w16)


def _mixed_bwd(res, g):
    x16, w16 = res
    g16 = g.astype(jnp.bfloat16)
    dx = _bf16_dot(g16, w16, g.ndim - 1, 1)                        # (..., k)
    lead = tuple(range(g.ndim - 1))
    dw = _bf16_dot(x16, g16, lead, lead)                            # (k, n)
    return dx, dw


mixed_matmul.defvjp(_mixed_fwd, _mixed_bwd)

# CPU flags (Linux /proc/cpuinfo) of native bfloat16 arithmetic: x86's AVX-512-BF16 and
# AMX-BF16, Arm's BF16 extension.
_BF16_FLAGS = {"avx512_bf16", "amx_bf16", "bf16"}


def native_bfloat16(cpuinfo: str | None = None) -> bool | None:
    """Whether this CPU does bfloat16 arithmetic natively (the flags of `_BF16_FLAGS` in
    `cpuinfo`, default /proc/cpuinfo); None where that cannot be read (not Linux). Without
    it, bfloat16 matmuls ran no faster than float32 ones and `matmul_dtype="bfloat16"`
    trained slower (BENCHMARKS.md, "An AVX2 AMD EPYC without native bfloat16")."""
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo") as f:
                cpuinfo = f.read()
        except OSError:
            return None
    flags = set()
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip().lower() in ("flags", "features"):
            flags |= set(value.split())
    return bool(flags & _BF16_FLAGS) if flags else None


def bfloat16_warning(matmul_dtype: str, platform: str, cpuinfo: str | None = None
                     ) -> str | None:
    """A one-line warning when bfloat16 matmuls are asked of a CPU without native bfloat16
    arithmetic (`native_bfloat16`), else None."""
    if matmul_dtype != "bfloat16" or platform != "cpu" or native_bfloat16(cpuinfo) is not False:
        return None
    return ("this CPU has no native bfloat16 arithmetic (AVX-512-BF16, AMX or Arm BF16): "
            "--matmul-dtype bfloat16 is likely slower here than float32 (3DDC-D and 3DDC-S "
            "trained 1.3 times slower on an AVX2 AMD EPYC; BENCHMARKS.md)")


def _mixed_dot_general(lhs, rhs, dimension_numbers, precision=None,
                       preferred_element_type=None):
    """`nn.Dense`'s dot_general as `mixed_matmul` (Dense contracts lhs' last axis with the
    kernel's first)."""
    (lc, rc), (lb, rb) = dimension_numbers
    assert tuple(lc) == (lhs.ndim - 1,) and tuple(rc) == (0,) and not lb and not rb
    return mixed_matmul(lhs, rhs)


def dense(width: int, matmul_dtype: str = "float32") -> nn.Dense:
    """A Dense layer whose matmul runs in `matmul_dtype` (its parameters are float32 and
    named as a plain `nn.Dense`'s: checkpoints do not depend on it)."""
    if matmul_dtype not in MATMUL_DTYPES:
        raise UsageError(f"unknown matmul dtype {matmul_dtype!r}: choose one of "
                         f"{MATMUL_DTYPES}")
    return nn.Dense(width, dot_general=_mixed_dot_general if matmul_dtype == "bfloat16"
                    else None)


def _mlp(x: jnp.ndarray, hidden: Sequence[int], matmul_dtype: str = "float32") -> jnp.ndarray:
    for width in hidden:
        x = nn.relu(dense(width, matmul_dtype)(x))
    return x


class Actor(nn.Module):
    """Policy network; `out` raw outputs (3 for a deterministic head, 6 for tanh-Gaussian)."""

    net: str
    out: int
    scale: tuple[float, ...]
    lstm_size: int = 32
    hidden: Sequence[int] = (512, 512, 512)
    matmul_dtype: str = "float32"  # of the MLP's hidden layers

    @nn.compact
    def __call__(self, obs: jnp.ndarray, carry: Carry) -> tuple[jnp.ndarray, Carry]:
        x = obs * jnp.asarray(self.scale, obs.dtype)
        if self.net == "lstm":
            carry, x = nn.OptimizedLSTMCell(self.lstm_size)(carry, x)
            x = nn.relu(x)
        else:
            x = _mlp(x, self.hidden, matmul_dtype=self.matmul_dtype)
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
    matmul_dtype: str = "float32"  # of the hidden layers

    @nn.compact
    def __call__(self, obs: jnp.ndarray, action: jnp.ndarray, first: int | None = None
                 ) -> jnp.ndarray:
        """Q values (..., heads); of the first `first` heads only where given (TD3's actor
        loss needs Q1 alone: the other head is then not computed at all)."""
        x = jnp.concatenate([obs * jnp.asarray(self.scale, obs.dtype), action], axis=-1)
        qs = [nn.Dense(1)(_mlp(x, self.hidden, self.matmul_dtype))[..., 0]
              for _ in range(self.heads if first is None else first)]
        return jnp.stack(qs, axis=-1)


def reset_carry(carry: Carry, reset: jnp.ndarray) -> Carry:
    """Zero the carry where `reset` (shape: the carry's batch shape) is true."""
    return jax.tree.map(
        lambda c: jnp.where(jnp.reshape(reset, reset.shape + (1,)), 0.0, c), carry)
