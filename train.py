"""Train a navigation agent: `python train.py --algo td3` (SPEC section 5).

Approaches: --algo td3 (3DDC-D, LSTM actor), --algo sac (3DDC-S, LSTM actor),
--algo ddpg (3DNDRL-D, MLP), --algo sac --net mlp (3DNDRL-S); or --approach with the paper's
name. Every hyper-parameter of uavjax.agents.config.TrainConfig is an option (--help).
Writes RUN_DIR/{config.json, progress.csv, episodes.csv, tb/, checkpoints/};
--resume RUN_DIR continues a run from its last checkpoint.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

from uavjax import cli

# Options with a hand-written flag (cli.add_env_arguments or below); the rest of the
# TrainConfig fields become --field-name options automatically.
_MANUAL = {"algo", "net", "seq_len", "total_steps", "num_envs", "scenario", "task", "wind",
           "seed", "env_overrides"}
# The only option that --resume may change.
_RESUMABLE = {"total_steps"}


def _parser():
    from uavjax.agents.config import TrainConfig

    parser = cli.Parser(prog="train.py", description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=cli.ALGOS, default=None, help="default td3")
    parser.add_argument("--approach", choices=sorted(cli.APPROACHES),
                        help="paper name; sets --algo and --net")
    parser.add_argument("--net", choices=cli.NETS, help=TrainConfig.help("net"))
    parser.add_argument("--seq-len", type=cli.positive_int, help=TrainConfig.help("seq_len"))
    parser.add_argument("--total-steps", type=cli.positive_int,
                        help=TrainConfig.help("total_steps") + f" (default "
                        f"{TrainConfig.total_steps:,})")
    parser.add_argument("--num-envs", type=cli.positive_int, help=TrainConfig.help("num_envs"))
    parser.add_argument("--run-dir", default=None,
                        help="where logs and checkpoints go (default runs/<algo>-<net>-...)")
    parser.add_argument("--resume", default=None, metavar="RUN_DIR",
                        help="continue this run from its last checkpoint")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    cli.add_env_arguments(parser, defaults=False)
    for field in dataclasses.fields(TrainConfig):
        if field.name in _MANUAL:
            continue
        kind = {int: cli.non_negative_int, float: cli.finite_float}.get(
            type(field.default), cli.non_negative_int)
        parser.add_argument("--" + field.name.replace("_", "-"), type=kind, default=None,
                            help=f"{field.metadata['help']} (default {field.default})")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.approach:
        if args.algo or args.net:
            cli.fail(parser.prog, "--approach sets --algo and --net; give one or the other")
        args.algo, args.net = cli.APPROACHES[args.approach]

    import absl.logging

    from uavjax import checkpoint
    from uavjax.agents.config import TrainConfig

    absl.logging.set_verbosity(absl.logging.ERROR)  # orbax's warnings are not one-liners

    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig)
             if f.name != "env_overrides" and getattr(args, f.name, None) is not None}
    if args.no_wind:
        given["wind"] = False
    if args.resume:
        if args.run_dir:
            cli.fail(parser.prog, "--resume RUN_DIR names the run; drop --run-dir")
        run_dir = Path(args.resume)
        if not run_dir.is_dir():
            cli.fail(parser.prog, f"run directory not found: {run_dir}")
        try:
            saved = checkpoint.read_config(run_dir)
        except checkpoint.CheckpointError as err:
            cli.fail(parser.prog, str(err))
        for name, value in given.items():
            if name not in _RESUMABLE and value != getattr(saved, name):
                cli.fail(parser.prog, f"{run_dir} was trained with {name}="
                         f"{getattr(saved, name)!r}, not {value!r}; --resume takes the run's "
                         f"options (only --total-steps may change)")
        config = dataclasses.replace(saved, **{k: v for k, v in given.items()
                                               if k in _RESUMABLE})
    else:
        config = TrainConfig(**given)
    try:
        config = config.resolve()
        import uavjax.envs as envs
        envs.make_config(**config.env_kwargs())  # env options checked before any work
    except ValueError as err:
        cli.fail(parser.prog, str(err))
    if not args.resume:
        run_dir = Path(args.run_dir or _default_run_dir(config))

    from uavjax import training

    cli.enable_compilation_cache()
    wind = "wind" if config.wind else "no wind"
    print(f"train.py: {config.algo} ({config.net}), scenario {config.scenario}, {config.task}, "
          f"{wind}, {config.num_envs} envs, {config.total_steps:,} steps -> {run_dir}",
          flush=True)
    start = time.time()
    try:
        result = training.train(config, run_dir, resume=bool(args.resume),
                                progress=not args.no_progress)
    except checkpoint.CheckpointError as err:
        cli.fail(parser.prog, str(err))
    except training.NonFiniteError as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\n{parser.prog}: interrupted; continue with: python train.py --resume "
              f"{run_dir}", file=sys.stderr)
        return 130
    print(f"train.py: done in {time.time() - start:.0f} s: step {int(result['step']):,}, eval "
          f"success {result['eval_success']:.2f}, collision {result['eval_collision']:.2f}, "
          f"time-out {result['eval_timeout']:.2f}; policy: uavjax.load_policy('{run_dir}')")
    return 0


def _default_run_dir(config) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return (f"runs/{config.algo}-{config.net}-s{config.scenario}-{config.task}-"
            f"seed{config.seed}-{stamp}")


if __name__ == "__main__":
    raise SystemExit(main())
