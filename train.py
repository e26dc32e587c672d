"""Train a navigation agent: `python train.py --algo td3`.

Approaches: --algo td3 (3DDC-D, LSTM actor), --algo sac (3DDC-S, LSTM actor),
--algo ddpg (3DNDRL-D, MLP), --algo sac --net mlp (3DNDRL-S); or --approach with the paper's
name. Every field of the config tree (uavjax.agents.config.TrainConfig and its EnvConfig)
is an option. Writes RUN_DIR/{config.json, progress.csv, episodes.csv, tb/, checkpoints/};
--resume RUN_DIR continues a run from its last checkpoint; Ctrl-C (SIGINT) or SIGTERM (`kill`,
a scheduler's stop) ends a run with the command that continues it (SIGTERM once every seed
holds the checkpoint being written).

--seeds 0,1,2 trains one independent agent per seed in one process (vmapped), each into
its own run directory RUN_DIR/seed<S>/; --resume RUN_DIR resumes all of them.
--paper trains every learned approach of the paper in both scenarios (navigation, wind on,
each with its budget of uavjax.agents.config.PAPER_BUDGETS) into
RUN_DIR/<approach>-s<scenario>/seed<S>/ (default runs/paper-train), skipping the seeds that
finished and resuming those that did not; `python eval.py --paper` then finds them.
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import signal
import sys
import time
from pathlib import Path

from uavjax import cli

# The options that --resume may change (neither touches the training state).
_RESUMABLE = {"total_steps", "keep_checkpoints"}


def _on_sigterm(signum, frame):
    from uavjax import training

    training.STOP.set()  # the loop stops before its next chunk if the raise below is lost
    # (in a finaliser such as jax's gc callback; _train keeps Python from printing it there)
    if not training.SAVING.is_set():  # else once every seed's checkpoint of the step is written
        raise training.Stopped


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
    parser.add_argument("--seeds", type=cli.seed_list, default=None, metavar="S,S,...",
                        help="train one agent per seed in one process, into RUN_DIR/seed<S>/")
    parser.add_argument("--paper", action="store_true",
                        help="the paper's training sweep: every approach, both scenarios")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--devices", type=cli.positive_int, default=None, metavar="N",
                        help="split the batch over the first N devices (default all: one on "
                             "a plain CPU; uavjax.sharding)")
    parser.add_argument("--distributed", action="store_true",
                        help="multi-host: call jax.distributed.initialize() first (cluster "
                             "settings from the environment)")
    names = cli.add_config_arguments(parser, TrainConfig, title="training options")
    return parser, names


def main(argv: list[str] | None = None) -> int:
    parser, names = _parser()
    args = parser.parse_args(argv)
    prog = parser.prog

    from uavjax import checkpoint, training
    from uavjax.agents.config import APPROACHES, TrainConfig
    from uavjax.configtree import diff

    given = cli.given_options(args, names)
    if args.distributed:
        import jax

        jax.distributed.initialize()
    if args.seeds is not None and "seed" in given:
        cli.fail(prog, "--seed and --seeds: give one or the other")
    if args.paper:
        again = shlex.join(["python", "train.py", *(sys.argv[1:] if argv is None else argv)])
        return _paper(prog, args, given, again)
    if args.approach:
        if "algo" in given or "net" in given:
            cli.fail(prog, "--approach sets --algo and --net; give one or the other")
        given |= APPROACHES[args.approach]
    seeds = args.seeds
    try:
        if args.resume:
            if args.run_dir:
                cli.fail(prog, "--resume RUN_DIR names the run; drop --run-dir")
            if seeds is not None:
                cli.fail(prog, "--resume continues the run's own seeds; drop --seeds")
            run_dir = args.resume
            if not run_dir.is_dir():
                cli.fail(prog, f"run directory not found: {run_dir}")
            group = training.group_seeds(run_dir)
            seeds = group if group and checkpoint.latest_step(run_dir) is None else None
            saved = checkpoint.read_config(training.seed_dir(run_dir, seeds[0]) if seeds
                                           else run_dir)
            wanted = cli.build_config(TrainConfig, given, base=saved).resolve()
            for name, old, new in diff(saved, wanted):
                if name not in _RESUMABLE:
                    cli.fail(prog, f"{run_dir} was trained with {name}={old!r}, not {new!r}; "
                                   f"--resume takes the run's options (only --total-steps "
                                   f"and --keep-checkpoints may change)")
            config = wanted
        else:
            if given.get("init_from"):  # the source's algorithm and widths, unless given
                first = (seeds or [given.get("seed", TrainConfig.seed)])[0]
                source = training.learner_source_runs(given["init_from"], [first])[0]
                saved = checkpoint.learner_source_config(source)
                given = {name: getattr(saved, name) for name in checkpoint.NETWORK_FIELDS} | given
            config = cli.build_config(TrainConfig, given).resolve()
            run_dir = args.run_dir or _default_run_dir(config, seeds)
            if config.init_from:  # before the default run directory is made
                training.learner_sources(config, seeds or [config.seed])
    except checkpoint.CheckpointError as err:
        cli.fail(prog, str(err))
    except (ValueError, TypeError) as err:  # the config's own one-line checks
        cli.fail(prog, str(err))
    cli.check_writable_dir(prog, run_dir, "run directory")
    _check_devices(prog, args.devices, len(seeds or [config.seed]), config.num_envs)
    return _train(prog, config, run_dir, seeds, bool(args.resume), not args.no_progress,
                  args.devices)


def _check_devices(prog: str, devices: int | None, seeds: int, num_envs: int) -> None:
    from uavjax import training

    try:
        training.check_devices(devices, seeds, num_envs)
    except ValueError as err:
        cli.fail(prog, str(err))


def _train(prog: str, config, run_dir: Path, seeds: list[int] | None, resume: bool,
           progress: bool, devices: int | None, again: str | None = None) -> int:
    """One run (or a group of seeds) to its end; the exit code.

    A stopped run says how to continue: `again`, or else `--resume run_dir`.
    """
    import absl.logging
    import jax

    from uavjax import checkpoint, training
    from uavjax.agents.networks import bfloat16_warning

    absl.logging.set_verbosity(absl.logging.ERROR)  # orbax's warnings are not one-liners
    cli.enable_compilation_cache()
    env = config.env
    who = f"seeds {','.join(map(str, seeds))}" if seeds else f"seed {config.seed}"
    split = devices or len(jax.devices())
    print(f"train.py: {config.algo} ({config.net}), scenario {env.scenario}, {env.task}, "
          f"{'wind' if env.wind else 'no wind'}, {config.num_envs} envs, "
          f"{config.total_steps:,} steps, {who}"
          f"{f', split over {split} devices' if split > 1 else ''} -> {run_dir}", flush=True)
    warning = bfloat16_warning(config.matmul_dtype, jax.devices()[0].platform)
    if warning:
        print(f"{prog}: warning: {warning}", file=sys.stderr, flush=True)
    start = time.time()
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    hook = sys.unraisablehook

    def quiet_stops(unraisable):  # the handler's raise, lost in a finaliser: STOP has it
        if not issubclass(unraisable.exc_type, training.Stopped):
            hook(unraisable)

    sys.unraisablehook = quiet_stops
    try:
        if seeds:
            results = training.train_group(config, seeds, run_dir, resume=resume,
                                           progress=progress, devices=devices)
            dirs = [training.seed_dir(run_dir, s) for s in seeds]
        else:
            results = [training.train(config, run_dir, resume=resume, progress=progress,
                                      devices=devices)]
            dirs = [run_dir]
    except checkpoint.CheckpointError as err:
        cli.fail(prog, str(err))
    except (training.NonFiniteError, checkpoint.CheckpointWriteError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, training.Stopped) as err:
        stopped = isinstance(err, training.Stopped)
        again = again or shlex.join(["python", "train.py", "--resume", str(run_dir)])
        print(f"\n{prog}: {'terminated (SIGTERM)' if stopped else 'interrupted'}; continue "
              f"with: {again}", file=sys.stderr)
        return 143 if stopped else 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.unraisablehook = hook
        training.STOP.clear()
    for result, path in zip(results, dirs):
        print(f"train.py: done in {time.time() - start:.0f} s: step {int(result['step']):,}, "
              f"eval success {result['eval_success']:.2f}, collision "
              f"{result['eval_collision']:.2f}, time-out {result['eval_timeout']:.2f}; "
              f"policy: uavjax.load_policy('{path}')")
    return 0


# Options that --paper sets itself (and every env.* option: the paper's environment).
_PAPER_SETS = {"algo", "net", "total_steps"}


def _paper(prog: str, args, given: dict, again: str) -> int:
    """The paper's sweep, one group of seeds per approach and scenario; the exit code.

    `again` is the sweep's own command line: a stopped group says to rerun it.
    """
    from uavjax import checkpoint, training
    from uavjax.agents.config import APPROACHES, PAPER_BUDGETS, TrainConfig
    from uavjax.configtree import diff

    if args.approach or args.resume:
        cli.fail(prog, "--paper trains every approach: drop --approach / --resume")
    fixed = sorted(k for k in given if k in _PAPER_SETS or k.startswith("env."))
    if fixed:
        cli.fail(prog, f"--paper sets {', '.join(fixed)} itself (the paper's environment, "
                       "PAPER_BUDGETS)")
    seeds = args.seeds if args.seeds is not None else [given.pop("seed", 0)]
    root = args.run_dir or Path("runs") / "paper-train"
    cli.check_writable_dir(prog, root, "run directory")
    plan = []
    try:
        for (approach, scenario), budget in PAPER_BUDGETS.items():
            preset = APPROACHES[approach] | {"total_steps": budget, "env.scenario": scenario}
            config = cli.build_config(TrainConfig, given | preset).resolve()
            group_dir = root / f"{approach}-s{scenario}"
            todo = {"done": [], "resume": [], "new": []}
            for s in seeds:
                step = checkpoint.latest_step(training.seed_dir(group_dir, s))
                todo["new" if step is None else "done" if step >= budget else "resume"].append(s)
            if todo["resume"]:  # a sweep continues with the options it was started with
                saved = checkpoint.read_config(training.seed_dir(group_dir, todo["resume"][0]))
                for name, old, new in diff(saved, dataclasses.replace(config, seed=saved.seed)):
                    if name not in _RESUMABLE:
                        cli.fail(prog, f"{group_dir} was trained with {name}={old!r}, not "
                                       f"{new!r}")
            plan.append((approach, scenario, config, group_dir, todo))
    except (ValueError, TypeError, checkpoint.CheckpointError) as err:
        cli.fail(prog, str(err))
    for approach, scenario, config, group_dir, todo in plan:
        _check_devices(prog, args.devices, len(seeds), config.num_envs)
        print(f"train.py --paper: {approach} scenario {scenario}, {config.total_steps:,} "
              f"steps: " + ", ".join(f"{k} {v}" for k, v in todo.items() if v))
    for approach, scenario, config, group_dir, todo in plan:
        for key, resume in (("resume", True), ("new", False)):
            if todo[key]:
                code = _train(prog, config, group_dir, todo[key], resume,
                              not args.no_progress, args.devices, again)
                if code:
                    return code
    return 0


def _default_run_dir(config, seeds: list[int] | None) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    who = f"seeds{'-'.join(map(str, seeds))}" if seeds else f"seed{config.seed}"
    return Path(f"runs/{config.algo}-{config.net}-s{config.env.scenario}-{config.env.task}-"
                f"{who}-{stamp}")


if __name__ == "__main__":
    raise SystemExit(main())
