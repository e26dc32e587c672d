"""brax's own SAC (MLP) on the uavjax environment: a learnability check, not a paper approach.

    python benchmarks/brax_sac.py                       # scenario 2, wind on: the yardstick
    python benchmarks/brax_sac.py --scenario 1 --no-wind --total-steps 300000 --seed 1

By default it trains on train.py's task (scenario-2 navigation, wind on, episodes of 500
control steps) for 1 M transitions and evaluates every 1/30 of them (about train.py's
--eval-every).

Prints the periodic deterministic evaluation (64 episodes) with the wall-clock time and,
with --run-dir, writes it to RUN_DIR/progress.csv in train.py's column names, so that
`python -m uavjax.plot --success` can draw it beside uavjax's own runs.
"""

from __future__ import annotations

import csv
import functools
import time
from pathlib import Path

from uavjax import cli


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="benchmarks/brax_sac.py", description=__doc__.splitlines()[0])
    from uavjax.envs.config import EnvConfig

    env_options = cli.add_config_arguments(parser, EnvConfig, only=("scenario", "task", "wind"),
                                           title="environment")
    parser.add_argument("--seed", type=cli.integer, default=0, help="seed (default 0)")
    parser.add_argument("--total-steps", type=cli.positive_int, default=1_000_000)
    parser.add_argument("--episode-length", type=cli.positive_int, default=500)
    parser.add_argument("--num-envs", type=cli.positive_int, default=64)
    parser.add_argument("--num-evals", type=cli.positive_int, default=31,
                        help="evaluations, the first before training (default 31)")
    parser.add_argument("--run-dir", type=Path, default=None,
                        help="write progress.csv here (step, wall_s, eval_success, ...)")
    args = parser.parse_args(argv)

    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac

    import uavjax.envs as envs

    env = cli.run(parser.prog, envs.make, **(cli.given_options(args, env_options)
                                             | {"episode_length": args.episode_length}))
    start = time.time()

    rows = []

    def progress(step, m):
        rows.append({"step": step, "wall_s": round(time.time() - start, 1),
                     "eval_success": float(m["eval/episode_success"]),
                     "eval_collision": float(m["eval/episode_collision"]),
                     "eval_return": float(m["eval/episode_reward"])})
        if args.run_dir is not None:
            args.run_dir.mkdir(parents=True, exist_ok=True)
            with (args.run_dir / "progress.csv").open("w", newline="") as f:
                writer = csv.DictWriter(f, list(rows[0]))
                writer.writeheader()
                writer.writerows(rows)
        print(f"{time.time() - start:6.0f} s  env steps {step:>8}  "
              f"eval reward {float(m['eval/episode_reward']):6.1f}  "
              f"success {float(m['eval/episode_success']):.2f}  "
              f"collision {float(m['eval/episode_collision']):.2f}", flush=True)

    sac.train(
        environment=env, num_timesteps=args.total_steps, episode_length=args.episode_length,
        wrap_env_fn=envs.wrap_for_training, num_envs=args.num_envs,
        num_eval_envs=args.num_envs, batch_size=256, min_replay_size=2048,
        max_replay_size=args.total_steps, grad_updates_per_step=8,
        num_evals=args.num_evals, discounting=0.99, learning_rate=3e-4,
        seed=args.seed, deterministic_eval=True,
        network_factory=functools.partial(sac_networks.make_sac_networks,
                                          hidden_layer_sizes=(256, 256)),
        progress_fn=progress)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
