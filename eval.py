"""Evaluate trained policies and BUG2 with the paper's protocol (docs/design.md, "Evaluation").

    python eval.py --run-dir runs/3DDC-D-s2-nav [--scenario 2] [--task waypoint] [--trials 100]
    python eval.py --approach bug2 [--scenario 2] [--task nav]
    python eval.py --policy 3DDC-D-s2 [...]     (a shipped agent: python -m uavjax.zoo list)
    python eval.py --paper --policy all         (the paper's tables from the shipped agents)
    python eval.py --run-dir RUN --step N --seed 1    (checkpoint N on another trial set)
    python eval.py --run-dir RUN --choose [--last 8] --seed 1   (a checkpoint on a validation set)
    python eval.py --run-dir RUN --step chosen --scenario 2 --task waypoint   (... then fly it)
    python eval.py --run-dir GROUP [--step chosen]   (every seed<S>/ run, and over the seeds)
    python eval.py --run-dir RUN --video [--video-trials 3] [--video-format gif]
    python eval.py --paper [--runs runs] [--run-dir DIR ...] [--out runs/paper]
    python eval.py --held-out [--run-dir DIR ...] [--trials 100] [--out runs/held-out]
    python eval.py --robustness --policy 3DDC-D-s2 [--factors beam_dropout ...] [--out DIR]

All trials of an approach are one jitted batched rollout, and every approach sees the same
seeded targets and wind (--seed picks the set). One evaluation prints its table and writes
<stem>.json (summary), <stem>.csv (one row per trial) and <stem>.png (the trajectories) to
--out (default: the run's eval/ folder, or runs/3DBUG2/ for BUG2). Given a group's folder
(train.py --seeds) it evaluates each seed<S>/ run (outputs in its eval/, or --out/seed<S>)
and writes the figures over the seeds, mean and 95 % interval (a bootstrap over seeds and
trials), to the group's eval/<stem>.json (or --out) beside each seed's. --paper runs the whole
sweep, 2 scenarios x 2 tasks x 5 approaches (an agent per scenario, flown on both tasks, as
in the paper), with the runs of each (approach, scenario) given by --run-dir or found under
--runs (to any depth: the seed<S>/ runs of `train.py --seeds` or `--paper`; per training
seed the run trained longest), and writes tables.md (the paper's Tables 1 and 2, ours
beside theirs: the mean over the training seeds with a 95 % interval), results.json (the
cells and every run's figures), trials/*.csv and one trajectory figure per setting to --out
(default runs/paper; `--out docs/paper` publishes them in the repository). Existing results
are never replaced without --overwrite (with it, a finished --paper sweep removes the
folder's trials/ and figures that it did not write). --video also films the first trials of a single
evaluation (uavjax.video: MuJoCo's offscreen renderer) to <stem>.mp4 (or .gif).

--scenario random (and a random-world run by default) flies random worlds drawn from the
held-out world ids (uavjax.envs.worlds: training never draws them), one per trial;
--held-out flies BUG2 and every --run-dir on the same held-out worlds and writes
held-out.md (their table; a group's folder gives a row per seed and a line over the seeds),
results.json, trials/, the maps of the first trials and success against the obstacle count
(default runs/held-out).

--blocked-targets P draws that fraction of one evaluation's navigation targets with an
obstacle in the way (the straight line from the start passes within the collision range of
a riser), a diagnostic of how well an agent detours; its outputs' stem ends in -blockedP.

Sensor faults (--lidar-noise-std, --lidar-bias, --beam-dropout, --dropout-reads,
--stuck-beam, --target-noise-std, --velocity-noise-std; uavjax.envs.faults) fly one
evaluation with faulty sensors (BUG2: a faulty scan), and dynamics ranges (--mass-scale LO
HI, --motor-scale, --latency, ...; uavjax.envs.dynamics) on other vehicles, on the same
trials; the outputs' stem names them. --robustness flies BUG2 and every --run-dir /
--policy against each factor of --factors over its grid (eval_modes.ROBUSTNESS: the faults,
the vehicle's factors, and "combined", all of the target extremes at once scaled by its
value), one at a time, and writes robustness.md, results.json and robustness.png (default
runs/robustness).

--choose flies each kept checkpoint of a run trained with --keep-checkpoints (the last
--last of them) on a validation set of trials (--seed, default 1: never the protocol's seed 0)
in three settings, the scenario-2 waypoint mission, scenario-2 navigation and held-out random
worlds, all in one process (each setting compiles once), writes choose.md (a table, one row
per checkpoint), choose.json and trials/ (default RUN/choose-seed<S>), and names the
checkpoint with the highest mission success (ties: the higher navigation success, then the
higher held-out success, then the later step). Fly that one on seed 0 with --step N, or
--step chosen (read from the run's choose-seed<S>/choose.json; of each seed's run, for a
group). Given a group's folder (train.py --seeds), it chooses for each seed<S>/ run in turn
(outputs in each run's folder, or --out/seed<S>).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from uavjax import cli

BUG2_NAMES = ("bug2", "3DBUG2")
CHOSEN = "chosen"  # --step chosen (uavjax.eval_modes.CHOSEN)
# The environment options of an evaluation, with the sensor faults and the dynamics ranges
# (`_varied`); every other EnvConfig field is the paper's (and in random worlds the default
# layout family, from the held-out world ids).
ENV_OPTIONS = ("scenario", "task", "wind", "episode_length", "num_pillars", "num_boxes",
               "blocked_targets")


def _varied() -> tuple[str, ...]:
    """The EnvConfig fields of the sensor faults and the dynamics ranges (uavjax.envs.faults,
    uavjax.envs.dynamics): options of one evaluation, which --robustness sweeps itself."""
    from uavjax.envs import dynamics, faults

    return faults.FIELDS + dynamics.FIELDS


def _parser() -> tuple[cli.Parser, list[str]]:
    from uavjax.agents.config import APPROACHES
    from uavjax.envs.config import EnvConfig

    parser = cli.Parser(prog="eval.py", description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run-dir", action="append", default=[], type=Path,
                        help="a training run (with --paper and --held-out: may repeat)")
    parser.add_argument("--policy", action="append", default=[], metavar="NAME",
                        help="a shipped agent (python -m uavjax.zoo list), flown as a "
                             "--run-dir; 'all': every shipped agent (with --paper and "
                             "--held-out: may repeat)")
    parser.add_argument("--step", type=_step_arg, default=None, metavar="N",
                        help="the run's checkpoint N (default its latest; a run trained with "
                             "--keep-checkpoints holds every one), or 'chosen': the one its "
                             "--choose chose (of each seed's run, for a group)")
    parser.add_argument("--approach", default=None, choices=BUG2_NAMES + tuple(APPROACHES),
                        help="bug2 (or 3DBUG2); with --run-dir, a check of the run's approach")
    parser.add_argument("--trials", type=cli.positive_int, default=100, help="default 100")
    parser.add_argument("--seed", type=cli.integer, default=None,
                        help="seed of the trial set: targets, wind (default 0; 1 with "
                             "--choose)")
    parser.add_argument("--out", type=Path, default=None, help="output folder")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace results already in the output folder")
    parser.add_argument("--no-figure", action="store_true", help="skip the trajectory PNGs")
    parser.add_argument("--video", action="store_true",
                        help="also film the first --video-trials trials (mp4, or gif)")
    parser.add_argument("--video-trials", type=cli.positive_int, default=3, help="default 3")
    parser.add_argument("--video-format", choices=("mp4", "gif"), default=None,
                        help="default mp4 where imageio-ffmpeg is installed (the video "
                             "extra), else gif")
    parser.add_argument("--choose", action="store_true",
                        help="choose a checkpoint of --run-dir (of each seed's run, for a "
                             "group) on a validation set (--seed)")
    parser.add_argument("--last", type=cli.positive_int, default=None, metavar="K",
                        help="--choose: among the run's last K checkpoints (default all)")
    parser.add_argument("--paper", action="store_true", help="the whole sweep of the paper")
    parser.add_argument("--held-out", action="store_true",
                        help="BUG2 and every --run-dir on the same held-out random worlds")
    parser.add_argument("--robustness", action="store_true",
                        help="BUG2 and every --run-dir / --policy against each sensor fault "
                             "and vehicle factor over a grid (one at a time)")
    parser.add_argument("--factors", nargs="+", default=None, metavar="FACTOR",
                        help="--robustness: the factors to sweep (default all): "
                             "lidar_noise_std lidar_bias beam_dropout target_noise_std "
                             "velocity_noise_std mass_scale inertia_scale com_offset "
                             "motor_scale rotor_tau drag_scale vel_gain_scale latency "
                             "wind_sigma_scale combined")
    parser.add_argument("--runs", type=Path, default=None,
                        help="--paper: folder searched for runs (default runs)")
    parser.add_argument("--scenarios", type=int, nargs="+", choices=(1, 2), default=(1, 2),
                        help="--paper: scenarios to sweep (default 1 2)")
    parser.add_argument("--tasks", nargs="+", choices=("nav", "waypoint"),
                        default=("nav", "waypoint"), help="--paper: tasks (default both)")
    offered = ENV_OPTIONS + _varied()
    env_options = cli.add_config_arguments(
        parser, EnvConfig, only=offered, title="environment (unset: the run's scenario, "
        "or 2 for BUG2; nav; wind on; the task's time limit)",
        defaults=dict.fromkeys(offered))
    return parser, env_options


def main(argv: list[str] | None = None) -> int:
    parser, env_options = _parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    env = cli.given_options(args, env_options)
    args.run_dir += _shipped(prog, args.policy, args.paper)
    mode = _check(prog, args, env)

    from uavjax import eval_modes as modes

    cli.enable_compilation_cache()
    seed = args.seed if args.seed is not None else (1 if mode == "choose" else 0)
    opts = modes.Options(trials=args.trials, seed=seed, out=args.out,
                         overwrite=args.overwrite, figure=not args.no_figure)
    run_dir = args.run_dir[0] if args.run_dir else None
    approach = None if args.approach in BUG2_NAMES else args.approach
    video = modes.Video(args.video_trials, args.video_format) if args.video else None
    if mode == "single" and run_dir is not None and None not in modes.runs_of(run_dir) \
            and video is None:
        mode = "group"  # a group's folder (train.py --seeds): every seed's run
    calls = {
        "choose": lambda: modes.choose(run_dir, env, opts, args.last),
        "held-out": lambda: modes.held_out(args.run_dir, env, opts, args.step),
        "paper": lambda: modes.paper(args.run_dir, args.runs, env, opts,
                                     tuple(args.scenarios), tuple(args.tasks),
                                     search=not args.policy or args.runs is not None),
        "robustness": lambda: modes.robustness(args.run_dir, env, opts, args.factors,
                                               args.step),
        "group": lambda: modes.group(run_dir, env, opts, args.step, approach),
        "single": lambda: modes.single(run_dir, env, opts, args.step, approach, video),
    }
    cli.run(prog, calls[mode])
    return 0


def _shipped(prog: str, names: list[str], paper: bool) -> list[Path]:
    """The folders of the shipped agents named (uavjax.zoo; 'all': every one, or with
    --paper the paper's, named <approach>-s<scenario>); an unknown name: one line."""
    from uavjax import zoo

    known = zoo.names()
    if "all" in names:
        names = [n for n in names if n != "all"] + (zoo.paper_names() if paper else known)
    for name in names:
        if name not in known:
            cli.fail(prog, f"unknown policy {name!r}: the shipped are {', '.join(known)}")
    return [_relative(zoo.ROOT / name) for name in dict.fromkeys(names)]


def _relative(path: Path) -> Path:
    """`path` from the working folder where it lies inside it (as results name the runs:
    policies/3DDC-D-s2 from the repository, not the checkout's absolute path), else as is."""
    try:
        return path.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        return path


def _check(prog: str, args, env: dict) -> str:
    """The mode of the command line (choose, held-out, paper or single), after the checks of
    its options (each a one-line error with exit code 2)."""
    for run_dir in args.run_dir:
        if not run_dir.is_dir():
            cli.fail(prog, f"run directory not found: {run_dir}")
    if env.get("scenario") != "random" and {"num_pillars", "num_boxes"} & set(env):
        cli.fail(prog, "--num-pillars and --num-boxes go with --scenario random")
    modes = [m for m, on in (("choose", args.choose), ("held-out", args.held_out),
                             ("paper", args.paper), ("robustness", args.robustness)) if on]
    if len(modes) > 1:
        cli.fail(prog, "--choose, --held-out, --paper and --robustness are modes of their "
                       "own: give one")
    mode = modes[0] if modes else "single"
    if args.factors is not None and mode != "robustness":
        cli.fail(prog, "--factors goes with --robustness")
    if "blocked_targets" in env and mode != "single":
        cli.fail(prog, "--blocked-targets weights one evaluation's targets: drop --choose, "
                       "--held-out and --paper")
    if set(_varied()) & set(env) and mode != "single":
        cli.fail(prog, "sensor faults and dynamics ranges go with one evaluation "
                       "(--robustness sweeps them itself)")
    if args.last is not None and mode != "choose":
        cli.fail(prog, "--last goes with --choose")
    if args.runs is not None and mode != "paper":
        cli.fail(prog, "--runs goes with --paper")
    if args.video and mode != "single":
        cli.fail(prog, "--video films one evaluation: give --run-dir RUN or --approach bug2")
    if mode == "choose":
        if args.policy:
            cli.fail(prog, "a shipped agent holds one checkpoint: --choose goes with --run-dir")
        if args.approach is not None:
            cli.fail(prog, "--choose flies one --run-dir's checkpoints: drop --approach")
        if {"scenario", "task", "num_pillars", "num_boxes"} & set(env):
            cli.fail(prog, "--choose flies its three settings (the scenario-2 mission and "
                           "navigation, held-out worlds): drop --scenario and --task")
        if len(args.run_dir) != 1 or args.step is not None:
            cli.fail(prog, "--choose takes one --run-dir (and no --step: it flies each "
                           "checkpoint)")
    elif mode == "held-out":
        if args.approach is not None or "scenario" in env:
            cli.fail(prog, "--held-out flies BUG2 and the --run-dirs in random worlds: drop "
                           "--approach and --scenario")
    elif mode == "robustness":
        if args.approach is not None:
            cli.fail(prog, "--robustness flies BUG2 and the --run-dirs / --policy agents: "
                           "drop --approach")
        if isinstance(args.step, int) and len(args.run_dir) != 1:
            cli.fail(prog, "--step N picks a checkpoint of one --run-dir")
    elif mode == "paper":
        if {"scenario", "task"} & set(env) or args.approach is not None:
            cli.fail(prog, "--paper sweeps every approach: use --scenarios and --tasks "
                           "instead of --scenario, --task and --approach")
        if args.step is not None:
            cli.fail(prog, "--paper evaluates each run's latest checkpoint: drop --step")
    else:
        if len(args.run_dir) > 1:
            cli.fail(prog, "one --run-dir at a time (or --paper or --held-out for several)")
        bug2 = args.approach in BUG2_NAMES
        if bug2 == bool(args.run_dir):
            cli.fail(prog, "give --run-dir RUN (a trained policy) or --approach bug2, or "
                           "--paper" if not bug2 else "--approach bug2 takes no --run-dir")
    return mode


def _step_arg(text: str) -> int | str:
    if text == CHOSEN:
        return text
    try:
        return cli.positive_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a checkpoint step or {CHOSEN!r}, got "
                                         f"{text!r}") from None


if __name__ == "__main__":
    raise SystemExit(main())
