"""Benchmarks: `python -m uavjax.bench env|learner [...]`.

`env` times the batched environment (vmap + time limit + auto-reset, lidar and wind on,
random actions) and splits one control step into its parts: the `mjx.step` physics alone,
the low-level controller and drag on top of it, and the 20-beam lidar scan.

`learner` times the jitted training chunk of each approach at the training defaults
(`TrainConfig`): transitions/s and gradient updates/s while training, and the same chunk
with no updates (acting + env + replay insert) to split the cost.
"""

from __future__ import annotations

import platform
import time
from typing import Callable

from uavjax import cli
from uavjax.agents.config import APPROACHES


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


def bench_learner(algo: str, net: str, num_envs: int, updates_per_step: int,
                  chunks: int) -> dict:
    """Training throughput of one approach: the chunk with and without its updates."""
    import dataclasses

    import jax

    from uavjax import training
    from uavjax.agents.config import TrainConfig

    base = TrainConfig(algo=algo, net=net, num_envs=num_envs, learning_starts=0,
                       updates_per_step=updates_per_step).resolve()
    seconds = {}
    for u in (updates_per_step, 0):
        trainer = training.make_trainer(dataclasses.replace(base, updates_per_step=u))
        ts = trainer.init()
        for _ in range(2):  # compile, then fill the buffer past one sequence
            ts, out = trainer.chunk(ts)
        jax.block_until_ready(ts)
        start = time.perf_counter()
        for _ in range(chunks):
            ts, out = trainer.chunk(ts)
        jax.block_until_ready(ts)
        seconds[u] = (time.perf_counter() - start) / chunks
    steps = base.chunk_steps
    t_all, t_env = seconds[updates_per_step], seconds[0]
    updates = updates_per_step * steps
    return {
        "approach": f"{algo}-{net}", "num_envs": num_envs, "updates_per_step": updates_per_step,
        "transitions_per_s": num_envs * steps / t_all,
        "updates_per_s": updates / t_all,
        "samples_per_s": updates * base.batch_size / t_all,
        "env_only_transitions_per_s": num_envs * steps / t_env,
        "update_only_per_s": updates / max(t_all - t_env, 1e-9),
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
    learner_p = sub.add_parser("learner", help="training throughput of each approach")
    learner_p.add_argument("--approach", nargs="+", default=sorted(APPROACHES),
                           choices=sorted(APPROACHES))
    learner_p.add_argument("--num-envs", type=cli.positive_int, default=64)
    learner_p.add_argument("--updates-per-step", type=cli.positive_int, default=4)
    learner_p.add_argument("--chunks", type=cli.positive_int, default=4,
                           help="timed chunks (of 25 env steps) per measurement")
    args = parser.parse_args(argv)
    if args.what == "learner":
        return _print_learner(args)

    print(f"uavjax env benchmark: scenario {args.scenario}, nav task, wind on, lidar 20 beams; "
          f"{_machine()}; {args.steps} control steps x {args.repeats} repeats")
    cols = ["num_envs", "ctrl_steps_per_s", "physics_steps_per_s", "ms_per_ctrl_step",
            "ms_mjx_step", "ms_controller_drag", "ms_lidar", "ms_rest"]
    print(" | ".join(f"{c:>18}" for c in cols))
    for n in args.num_envs:
        row = bench_env(n, args.steps, args.scenario, args.repeats)
        print(" | ".join(f"{row[c]:>18,.0f}" if c.endswith("per_s") or c == "num_envs"
                         else f"{row[c]:>18.2f}" for c in cols), flush=True)
    return 0


def _machine() -> str:
    import jax

    return (f"jax {jax.__version__} on {jax.devices()[0].platform} "
            f"({platform.processor() or platform.machine()})")


def _print_learner(args) -> int:
    print(f"uavjax learner benchmark: scenario 2, nav, wind on, training defaults, "
          f"{args.num_envs} envs, {args.updates_per_step} updates per env step; {_machine()}")
    cols = ["approach", "transitions_per_s", "updates_per_s", "samples_per_s",
            "env_only_transitions_per_s", "update_only_per_s"]
    print(" | ".join(f"{c:>26}" for c in cols))
    for name in args.approach:
        algo, net = APPROACHES[name]["algo"], APPROACHES[name]["net"]
        row = bench_learner(algo, net, args.num_envs, args.updates_per_step, args.chunks)
        row["approach"] = f"{name} ({algo}-{net})"
        print(" | ".join(f"{row[c]:>26}" if c == "approach" else f"{row[c]:>26,.0f}"
                         for c in cols), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
