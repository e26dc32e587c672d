"""BUG2: altitude first, then around a riser to a target behind it (scenario 2, no wind).

The empty-arena check (every random target reached, in wind) runs through eval.py in
test_eval.py.
"""

import jax
import jax.numpy as jnp
import numpy as np

from conftest import jitted
from uavjax.baselines import bug2
from uavjax.envs import controller
from uavjax.envs.config import RISER_RADIUS


def fly(env, target, steps):
    """One BUG2 episode to `target` (positions, modes, per-step metrics), jitted."""
    cfg = bug2.Bug2Config()

    @jax.jit
    def run(key):
        state = env.reset(key)
        state = state.replace(info={**state.info, "target": target})

        def step(c, _):
            state, carry = c
            data = state.pipeline_state
            action, carry = bug2.plan(env, cfg, env.position(data),
                                      controller.yaw_of(env.quaternion(data)), target,
                                      env.scan(data, bug2.NUM_BEAMS), carry)
            state = env.step(state, action)
            out = (env.position(state.pipeline_state), carry.mode, action,
                   state.metrics["success"], state.metrics["collision"])
            return (state, carry), out

        _, out = jax.lax.scan(step, (state, bug2.initial_state()), None, length=steps)
        return out

    return jax.device_get(run(jax.random.PRNGKey(0)))


def test_bug2_climbs_first_then_goes_around_a_riser():
    env = jitted(2, "nav", False).env
    target = jnp.array([3.5, 3.5, 3.2])  # behind the riser at (2, 2), 0.7 m higher
    pos, mode, action, success, collision = fly(env, target, 400)
    end = int(np.argmax(success > 0))
    assert success[end] > 0 and not np.any(collision[:end + 1] > 0)
    assert np.all(np.abs(action) <= 1.0)
    # Altitude first: no horizontal motion to speak of until the target's height.
    climbing = mode == bug2.ALTITUDE
    assert climbing[0] and climbing.sum() >= 10
    assert np.max(np.linalg.norm(pos[climbing, :2], axis=1)) < 0.15
    assert abs(pos[np.argmin(climbing), 2] - 3.2) < 0.15
    # The riser was in the way: BUG2 followed its boundary, kept clear of it and left the
    # straight line start -> target by more than the riser's radius.
    path = pos[:end + 1, :2]
    assert np.any(mode[:end + 1] == bug2.FOLLOW)
    assert np.min(np.linalg.norm(path - np.array([2.0, 2.0]), axis=1)) > RISER_RADIUS + 0.5
    across = np.abs(path[:, 0] - path[:, 1]) / np.sqrt(2)
    assert np.max(across) > RISER_RADIUS + 0.3
    assert np.linalg.norm(pos[end] - np.asarray(target)) < 0.5
