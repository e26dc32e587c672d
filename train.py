"""Train a navigation agent: `python train.py --algo td3`.

Approaches (presets of the config tree, uavjax.agents.config.APPROACHES): --algo td3
(3DDC-D, LSTM actor), --algo sac (3DDC-S, LSTM actor), --algo ddpg (3DNDRL-D, MLP), --algo
sac --net mlp (3DNDRL-S); or --approach with the paper's name. Every field of the config
tree is an option below but the settings of an evaluation (eval.py's: a lidar bias, a stuck
beam, target noise, blocked targets); a preset's own values are listed beside the default.
Writes
RUN_DIR/{config.json, progress.csv, episodes.csv, tb/, checkpoints/}; --resume RUN_DIR
continues a run from its last checkpoint; Ctrl-C or SIGTERM ends a run with the command
that continues it.

--seeds 0,1,2 trains one independent agent per seed in one process (vmapped), each into
its own run directory RUN_DIR/seed<S>/; --resume RUN_DIR resumes all of them.
--paper trains every learned approach of the paper in both scenarios (navigation, wind on,
each with its budget of uavjax.agents.config.PAPER_BUDGETS) into
RUN_DIR/<approach>-s<scenario>/seed<S>/ (default runs/paper-train), skipping the seeds that
finished and resuming those that did not; `python eval.py --paper` then finds them.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from uavjax import cli


def _parser() -> tuple[cli.Parser, list[str]]:
    from uavjax.agents.config import APPROACHES, PRESETS, TrainConfig, preset_values

    parser = cli.Parser(prog="train.py", description=__doc__.splitlines()[0],
                        epilog=__doc__.split("\n\n", 1)[1],
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--approach", choices=list(APPROACHES),
                        help="paper name: its preset of --algo, --net and the values listed "
                             "beside the defaults below")
    parser.add_argument("--preset", choices=list(PRESETS),
                        help="a named preset on top of the approach's: paper = the paper's "
                             "hyper-parameters (the defaults listed below, without the "
                             "approach's own values); small = the approach's with 64-wide "
                             "MLP layers (a quick demo); randomised = the approach's on a "
                             "vehicle and sensors drawn at every reset from the ranges "
                             "listed below (for a real drone)")
    parser.add_argument("--run-dir", default=None, type=Path,
                        help="where logs and checkpoints go (default runs/<algo>-<net>-...)")
    parser.add_argument("--resume", default=None, metavar="RUN_DIR", type=Path,
                        help="continue this run from its last checkpoint")
    parser.add_argument("--seeds", type=cli.seed_list, default=None, metavar="S,S,...",
                        help="train one agent per seed in one process, into RUN_DIR/seed<S>/")
    parser.add_argument("--paper", action="store_true",
                        help="the paper's training sweep: every approach, both scenarios")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--devices", type=cli.positive_int, default=None, metavar="N",
                        help="split the batch over the first N devices (default all: one on "
                             "a plain CPU; uavjax.sharding)")
    names = cli.add_config_arguments(parser, TrainConfig, title="training options",
                                     presets=preset_values())
    return parser, names


def main(argv: list[str] | None = None) -> int:
    parser, names = _parser()
    args = parser.parse_args(argv)

    from uavjax import launch

    cli.enable_compilation_cache()
    request = launch.TrainRequest(
        options=cli.given_options(args, names), approach=args.approach, preset=args.preset,
        run_dir=args.run_dir,
        resume=args.resume, seeds=args.seeds, paper=args.paper, devices=args.devices,
        progress=not args.no_progress,
        command=shlex.join(["python", "train.py", *(sys.argv[1:] if argv is None else argv)]))
    return cli.run(parser.prog, launch.train_command, request, parser.prog)


if __name__ == "__main__":
    raise SystemExit(main())
