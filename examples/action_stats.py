"""What a policy's actions look like: each command's mean, spread and saturation.

    python examples/action_stats.py --run-dir runs/A --step 302400 [--run-dir runs/B ...]

Flies each run's checkpoint (default its latest; --step applies to every run) deterministically
for --episodes episodes (default 64, from --seed) of its own training env, at most --steps
control steps each (default 300), and prints, over the steps of the episodes still flying,
the mean and std of each action entry (forward speed, climb rate, yaw change; each in
[-1, 1]) and the fraction at the bounds (|a| > 0.99), then how the episodes ended. A policy
that turns in circles shows a yaw mean far from 0 with many time-outs (RESULTS.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uavjax import cli

COMMANDS = ("forward", "climb", "yaw")


def action_stats(policy, episodes: int, steps: int, seed: int) -> dict:
    """{"mean", "std", "low", "high"}: (3,) arrays over the live steps (low/high: the
    fraction below -0.99 / above 0.99), and the episodes' "success", "collision" and
    "flying" fractions after `steps` steps. The episodes are the evaluation's rollout
    (uavjax.evaluation.make_rollout, which records the actions)."""
    import jax

    from uavjax import envs, evaluation, protocol

    env = envs.UAVNavEnv(policy.config.env)
    fn, init = protocol.rollout_policy(env, policy)
    rollout = jax.jit(evaluation.make_rollout(env, fn, init, episodes, max_steps=steps,
                                              record=True))
    s = jax.device_get(rollout(policy.params, jax.random.PRNGKey(seed)))
    a = np.asarray(s.actions).reshape(-1, env.action_size)
    a = a[~np.isnan(a[:, 0])]  # the steps of the episodes still flying
    return {"mean": a.mean(0), "std": a.std(0), "low": (a < -0.99).mean(0),
            "high": (a > 0.99).mean(0), "success": float(np.mean(s.success > 0)),
            "collision": float(np.mean(s.collision > 0)), "flying": float(np.mean(s.timeout)),
            "live_steps": len(a)}


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="examples/action_stats.py", description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", action="append", type=Path, required=True,
                        help="a training run (may repeat)")
    parser.add_argument("--step", type=cli.positive_int, default=None,
                        help="checkpoint (default the latest)")
    parser.add_argument("--episodes", type=cli.positive_int, default=64, help="default 64")
    parser.add_argument("--steps", type=cli.positive_int, default=300,
                        help="control steps per episode at most (default 300)")
    parser.add_argument("--seed", type=cli.integer, default=0, help="episode set (default 0)")
    args = parser.parse_args(argv)

    from uavjax import checkpoint
    from uavjax.policy import load_policy

    for run_dir in args.run_dir:
        try:
            policy = load_policy(run_dir, args.step)
        except checkpoint.CheckpointError as err:
            cli.fail(parser.prog, str(err))
        r = action_stats(policy, args.episodes, args.steps, args.seed)
        print(f"{run_dir} (step {policy.step}): {r['live_steps']} steps of {args.episodes} "
              f"episodes; success {r['success']:.2f}, collision {r['collision']:.2f}, "
              f"still flying after {args.steps} steps {r['flying']:.2f}")
        for i, name in enumerate(COMMANDS):
            print(f"  {name:8s} mean {r['mean'][i]:+.2f}  std {r['std'][i]:.2f}  "
                  f"at -1 {r['low'][i]:.2f}  at +1 {r['high'][i]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
