"""Train a navigation agent: `python train.py --algo td3`.

Approaches: --algo td3 (3DDC-D, LSTM actor), --algo sac (3DDC-S, LSTM actor),
--algo ddpg (3DNDRL-D, MLP), --algo sac --net mlp (3DNDRL-S); or --approach with the paper's
name. Every field of the config tree (uavjax.agents.config.TrainConfig and its EnvConfig)
is an option. Writes RUN_DIR/{config.json, progress.csv, episodes.csv, tb/, checkpoints/};
--resume RUN_DIR continues a run from its last checkpoint.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from uavjax import cli

# The only option that --resume may change.
_RESUMABLE = {"total_steps"}


def _parser() -> tuple[cli.Parser, list[str]]:
    from uavjax.agents.config import APPROACHES, TrainConfig

    parser = cli.Parser(prog="train.py", description=__doc__.splitlines()[0],
                        epilog=__doc__.split("\n\n", 1)[1],
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--approach", choices=list(APPROACHES),
                        help="paper name, a preset of --algo and --net")
    parser.add_argument("--run-dir", default=None, type=Path,
                        help="where logs and checkpoints go (default runs/<algo>-<net>-...)")
    parser.add_argument("--resume", default=None, metavar="RUN_DIR", type=Path,
                        help="continue this run from its last checkpoint")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    names = cli.add_config_arguments(parser, TrainConfig, title="training options")
    return parser, names


def main(argv: list[str] | None = None) -> int:
    parser, names = _parser()
    args = parser.parse_args(argv)
    prog = parser.prog

    from uavjax import checkpoint
    from uavjax.agents.config import APPROACHES, TrainConfig
    from uavjax.configtree import diff

    given = cli.given_options(args, names)
    if args.approach:
        if "algo" in given or "net" in given:
            cli.fail(prog, "--approach sets --algo and --net; give one or the other")
        given |= APPROACHES[args.approach]
    try:
        if args.resume:
            if args.run_dir:
                cli.fail(prog, "--resume RUN_DIR names the run; drop --run-dir")
            run_dir = args.resume
            if not run_dir.is_dir():
                cli.fail(prog, f"run directory not found: {run_dir}")
            saved = checkpoint.read_config(run_dir)
            wanted = cli.build_config(TrainConfig, given, base=saved).resolve()
            for name, old, new in diff(saved, wanted):
                if name not in _RESUMABLE:
                    cli.fail(prog, f"{run_dir} was trained with {name}={old!r}, not {new!r}; "
                                   f"--resume takes the run's options (only --total-steps "
                                   f"may change)")
            config = wanted
        else:
            config = cli.build_config(TrainConfig, given).resolve()
            run_dir = args.run_dir or _default_run_dir(config)
    except checkpoint.CheckpointError as err:
        cli.fail(prog, str(err))
    except (ValueError, TypeError) as err:  # the config's own one-line checks
        cli.fail(prog, str(err))
    cli.check_writable_dir(prog, run_dir, "run directory")

    import absl.logging

    from uavjax import training

    absl.logging.set_verbosity(absl.logging.ERROR)  # orbax's warnings are not one-liners
    cli.enable_compilation_cache()
    env = config.env
    print(f"train.py: {config.algo} ({config.net}), scenario {env.scenario}, {env.task}, "
          f"{'wind' if env.wind else 'no wind'}, {config.num_envs} envs, "
          f"{config.total_steps:,} steps -> {run_dir}", flush=True)
    start = time.time()
    try:
        result = training.train(config, run_dir, resume=bool(args.resume),
                                progress=not args.no_progress)
    except checkpoint.CheckpointError as err:
        cli.fail(prog, str(err))
    except (training.NonFiniteError, checkpoint.CheckpointWriteError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted; continue with: python train.py --resume {run_dir}",
              file=sys.stderr)
        return 130
    print(f"train.py: done in {time.time() - start:.0f} s: step {int(result['step']):,}, eval "
          f"success {result['eval_success']:.2f}, collision {result['eval_collision']:.2f}, "
          f"time-out {result['eval_timeout']:.2f}; policy: uavjax.load_policy('{run_dir}')")
    return 0


def _default_run_dir(config) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path(f"runs/{config.algo}-{config.net}-s{config.env.scenario}-{config.env.task}-"
                f"seed{config.seed}-{stamp}")


if __name__ == "__main__":
    raise SystemExit(main())
