"""Train a navigation agent: `python train.py --algo td3` (SPEC section 5).

The environment is complete (uavjax.envs); the learners (recurrent TD3/SAC and the
DDPG/SAC-MLP baselines) are not implemented yet. This script already validates every
option it will take and says so plainly instead of pretending to train.
"""

from __future__ import annotations

from uavjax import cli


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="train.py", description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=cli.ALGOS, default="td3")
    parser.add_argument("--approach", choices=sorted(cli.APPROACHES),
                        help="paper name; sets --algo and --net")
    parser.add_argument("--net", choices=cli.NETS, help="default: lstm (td3, sac), mlp (ddpg)")
    parser.add_argument("--seq-len", type=cli.positive_int, default=8)
    parser.add_argument("--total-steps", type=cli.positive_int, default=1_000_000)
    parser.add_argument("--num-envs", type=cli.positive_int, default=64)
    parser.add_argument("--run-dir", default=None)
    parser.add_argument("--resume", default=None, metavar="RUN_DIR")
    cli.add_env_arguments(parser)
    args = parser.parse_args(argv)
    if args.approach:
        args.algo, args.net = cli.APPROACHES[args.approach]

    env = cli.make_env(parser.prog, args)
    print(f"train.py: the {args.algo} learner is not implemented yet (open issue: recurrent "
          "TD3/SAC and the DDPG/SAC-MLP baselines); nothing was trained.")
    print(f"The environment is ready: scenario {env.config.scenario}, task {env.config.task}, "
          f"wind {'on' if env.config.wind else 'off'}, obs {env.observation_size}, "
          f"action {env.action_size}. Try: python -m uavjax.bench env")
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
