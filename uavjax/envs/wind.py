"""Ornstein-Uhlenbeck wind in 3 axes and the drag through which it acts (docs/design.md)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def stationary_std(theta: float, sigma: float) -> float:
    """Standard deviation of the unclipped OU process at equilibrium."""
    return sigma / (2.0 * theta) ** 0.5 if theta > 0 else 0.0


def initial(rng: jax.Array, theta: float, sigma: float, max_speed: float) -> jnp.ndarray:
    """A fresh per-episode wind velocity (3,): a draw from the stationary law, clipped."""
    w = stationary_std(theta, sigma) * jax.random.normal(rng, (3,))
    return jnp.clip(w, -max_speed, max_speed)


def ou_step(
    wind: jnp.ndarray, rng: jax.Array, dt: float, theta: float, sigma: float, max_speed: float
) -> jnp.ndarray:
    """One Euler-Maruyama step of dw = -theta w dt + sigma dW (mean 0), clipped per axis."""
    noise = jax.random.normal(rng, wind.shape)
    w = wind - theta * wind * dt + sigma * jnp.sqrt(dt) * noise
    return jnp.clip(w, -max_speed, max_speed)


def drag_force(wind: jnp.ndarray, vel: jnp.ndarray, coeff: float) -> jnp.ndarray:
    """Linear aerodynamic drag (3,) in N pulling the vehicle towards the air velocity."""
    return coeff * (wind - vel)
