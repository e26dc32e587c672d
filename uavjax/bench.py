"""Benchmarks: `python -m uavjax.bench env [--num-envs N ...] [--steps T] [--scenario S]`.

`env` times the batched environment (vmap + time limit + auto-reset, lidar and wind on,
random actions) and splits one control step into its parts: the `mjx.step` physics alone,
the low-level controller and drag on top of it, and the 20-beam lidar scan.
"""

from __future__ import annotations

import platform
import time
from typing import Callable

from uavjax import cli


def _timed(fn: Callable, *args, repeats: int) -> float:
    """Seconds per call of a jitted `fn`, after two warm-up calls (compile, then steady)."""
    import jax

    for _ in range(2):
        jax.block_until_ready(fn(*args))
    start = time.perf_counter()
    for _ in range(repeats):
        out = fn(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - start) / repeats


def bench_env(num_envs: int, steps: int, scenario: int, repeats: int) -> dict:
    """Control and physics steps per second for `num_envs` envs, and the cost breakdown."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    import uavjax.envs as envs

    env = envs.make(scenario=scenario, task="nav", wind=True)
    batched = envs.wrap_for_training(env)
    state = jax.jit(batched.reset)(jax.random.split(jax.random.PRNGKey(0), num_envs))
    key = jax.random.PRNGKey(1)

    @jax.jit
    def rollout(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1, maxval=1)
            s = batched.step(s, a)
            return s, s.reward
        return jax.lax.scan(body, state, jax.random.split(key, steps))[1]

    t_rollout = _timed(rollout, state, key, repeats=repeats) / steps
    data = state.pipeline_state
    mx, substeps = env.mjx_model, env.config.substeps
    p = env.controller_params
    hover = jnp.full((num_envs, env.mj_model.nu), p.mass * p.gravity / 4)

    @jax.jit
    def physics_only(data):
        def body(d, _):
            return jax.vmap(lambda x: mjx.step(mx, x))(d.replace(ctrl=hover)), None
        return jax.lax.scan(body, data, None, length=substeps)[0].qpos

    zeros = jnp.zeros((num_envs, 3))
    cmd = jnp.tile(jnp.array([0.1, 0.0, 0.1]), (num_envs, 1))

    @jax.jit
    def controlled(data):
        sp = jax.vmap(env.setpoint)(data, cmd)
        return jax.vmap(env.physics)(data, *sp, zeros).qpos

    scan = jax.jit(jax.vmap(env.scan))
    t_phys = _timed(physics_only, data, repeats=repeats)
    t_ctrl = _timed(controlled, data, repeats=repeats)
    t_lidar = _timed(scan, data, repeats=repeats * 10)
    return {
        "num_envs": num_envs,
        "ctrl_steps_per_s": num_envs / t_rollout,
        "physics_steps_per_s": num_envs * substeps / t_rollout,
        "ms_per_ctrl_step": 1e3 * t_rollout,
        "ms_mjx_step": 1e3 * t_phys,
        "ms_controller_drag": 1e3 * max(t_ctrl - t_phys, 0.0),
        "ms_lidar": 1e3 * t_lidar,
        "ms_rest": 1e3 * max(t_rollout - t_ctrl - t_lidar, 0.0),
    }


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="python -m uavjax.bench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    env_p = sub.add_parser("env", help="environment throughput")
    env_p.add_argument("--num-envs", type=cli.positive_int, nargs="+",
                       default=[64, 256, 1024, 4096])
    env_p.add_argument("--steps", type=cli.positive_int, default=20,
                       help="control steps per timed rollout")
    env_p.add_argument("--scenario", type=int, choices=(1, 2), default=2)
    env_p.add_argument("--repeats", type=cli.positive_int, default=3)
    args = parser.parse_args(argv)

    import jax

    print(f"uavjax env benchmark: scenario {args.scenario}, nav task, wind on, lidar 20 beams; "
          f"jax {jax.__version__} on {jax.devices()[0].platform} "
          f"({platform.processor() or platform.machine()}); {args.steps} control steps x "
          f"{args.repeats} repeats")
    cols = ["num_envs", "ctrl_steps_per_s", "physics_steps_per_s", "ms_per_ctrl_step",
            "ms_mjx_step", "ms_controller_drag", "ms_lidar", "ms_rest"]
    print(" | ".join(f"{c:>18}" for c in cols))
    for n in args.num_envs:
        row = bench_env(n, args.steps, args.scenario, args.repeats)
        print(" | ".join(f"{row[c]:>18,.0f}" if c.endswith("per_s") or c == "num_envs"
                         else f"{row[c]:>18.2f}" for c in cols), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
