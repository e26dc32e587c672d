"""Evaluate trained policies and BUG2 with the paper's protocol (docs/design.md, "Evaluation").

    python eval.py --run-dir runs/3DDC-D-s2-nav [--scenario 2] [--task waypoint] [--trials 100]
    python eval.py --approach bug2 [--scenario 2] [--task nav]
    python eval.py --run-dir RUN --step N --seed 1    (checkpoint N on another trial set)
    python eval.py --run-dir RUN --choose [--last 8] --seed 1   (a checkpoint on a validation set)
    python eval.py --run-dir RUN --step chosen --scenario 2 --task waypoint   (... then fly it)
    python eval.py --run-dir GROUP [--step chosen]   (every seed<S>/ run, and over the seeds)
    python eval.py --run-dir RUN --video [--video-trials 3] [--video-format gif]
    python eval.py --paper [--runs runs] [--run-dir DIR ...] [--out runs/paper]
    python eval.py --held-out [--run-dir DIR ...] [--trials 100] [--out runs/held-out]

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

--scenario random flies random worlds drawn from the held-out world ids (uavjax.envs.worlds:
training never draws them), one per trial; --held-out flies BUG2 and every --run-dir on the
same held-out worlds and writes held-out.md (their table; a group's folder gives a row per
seed and a line over the seeds), results.json, trials/, the maps of the first trials and
success against the obstacle count (default runs/held-out).

--blocked-targets P draws that fraction of one evaluation's navigation targets with an
obstacle in the way (the straight line from the start passes within the collision range of
a riser), a diagnostic of how well an agent detours; its outputs' stem ends in -blockedP.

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
import json
from pathlib import Path

from uavjax import cli

BUG2_NAMES = ("bug2", "3DBUG2")
PAPER_OUT = Path("runs") / "paper"
HELD_OUT = Path("runs") / "held-out"
CHOSEN = "chosen"  # --step chosen: the checkpoint that the run's --choose chose
# The environment options of an evaluation; every other EnvConfig field is the paper's (and
# in random worlds the default layout family, from the held-out world ids).
ENV_OPTIONS = ("scenario", "task", "wind", "episode_length", "num_pillars", "num_boxes",
               "blocked_targets")


def main(argv: list[str] | None = None) -> int:
    from uavjax.envs.config import EnvConfig

    parser = cli.Parser(prog="eval.py", description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run-dir", action="append", default=[], type=Path,
                        help="a training run (with --paper: may repeat)")
    parser.add_argument("--step", type=_step_arg, default=None, metavar="N",
                        help="the run's checkpoint N (default its latest; a run trained with "
                             "--keep-checkpoints holds every one), or 'chosen': the one its "
                             "--choose chose (of each seed's run, for a group)")
    parser.add_argument("--approach", default=None,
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
    parser.add_argument("--runs", type=Path, default=None,
                        help="--paper: folder searched for runs (default runs)")
    parser.add_argument("--scenarios", type=int, nargs="+", choices=(1, 2), default=(1, 2),
                        help="--paper: scenarios to sweep (default 1 2)")
    parser.add_argument("--tasks", nargs="+", choices=("nav", "waypoint"),
                        default=("nav", "waypoint"), help="--paper: tasks (default both)")
    env_options = cli.add_config_arguments(
        parser, EnvConfig, only=ENV_OPTIONS, title="environment (unset: the run's scenario, "
        "or 2 for BUG2; nav; wind on; the task's time limit)",
        defaults=dict.fromkeys(ENV_OPTIONS))
    args = parser.parse_args(argv)
    env = cli.given_options(args, env_options)
    for run_dir in args.run_dir:
        if not run_dir.is_dir():
            cli.fail(parser.prog, f"run directory not found: {run_dir}")
    if env.get("scenario") == "random":
        env["held_out_worlds"] = True  # never a layout that training could have drawn
    elif {"num_pillars", "num_boxes"} & set(env):
        cli.fail(parser.prog, "--num-pillars and --num-boxes go with --scenario random")
    if "blocked_targets" in env and (args.choose or args.held_out or args.paper):
        cli.fail(parser.prog, "--blocked-targets weights one evaluation's targets: drop "
                              "--choose, --held-out and --paper")
    if args.last is not None and not args.choose:
        cli.fail(parser.prog, "--last goes with --choose")
    if args.choose:
        if args.paper or args.held_out or args.video or args.approach is not None:
            cli.fail(parser.prog, "--choose flies one --run-dir's checkpoints: drop --paper, "
                                  "--held-out, --video and --approach")
        if {"scenario", "task", "num_pillars", "num_boxes"} & set(env):
            cli.fail(parser.prog, "--choose flies its three settings (the scenario-2 mission "
                                  "and navigation, held-out worlds): drop --scenario and --task")
        if len(args.run_dir) != 1 or args.step is not None:
            cli.fail(parser.prog, "--choose takes one --run-dir (and no --step: it flies "
                                  "each checkpoint)")
        if args.seed == 0:
            cli.fail(parser.prog, "--choose on seed 0 would choose on the protocol's own "
                                  "trials: give another --seed (default 1)")
        args.seed = 1 if args.seed is None else args.seed
        return choose(parser.prog, args, env)
    args.seed = 0 if args.seed is None else args.seed
    if args.held_out:
        if args.paper or args.video or args.approach is not None or "scenario" in env:
            cli.fail(parser.prog, "--held-out flies BUG2 and the --run-dirs in random worlds: "
                                  "drop --paper, --video, --approach and --scenario")
        if isinstance(args.step, int) and len(args.run_dir) != 1:
            cli.fail(parser.prog, "--step N picks a checkpoint of one --run-dir (--step "
                                  "chosen: each run's chosen one)")
        return held_out(parser.prog, args, env | {"scenario": "random",
                                                  "held_out_worlds": True})
    if args.paper:
        if {"scenario", "task"} & set(env) or args.approach is not None:
            cli.fail(parser.prog, "--paper sweeps every approach: use --scenarios and --tasks "
                                  "instead of --scenario, --task and --approach")
        if args.video:
            cli.fail(parser.prog, "--video films one evaluation: give --run-dir RUN or "
                                  "--approach bug2 instead of --paper")
        if args.step is not None:
            cli.fail(parser.prog, "--paper evaluates each run's latest checkpoint: drop --step")
        return paper(parser.prog, args, env)
    if args.runs is not None:
        cli.fail(parser.prog, "--runs goes with --paper")
    if len(args.run_dir) > 1:
        cli.fail(parser.prog, "one --run-dir at a time (or --paper for a sweep)")
    bug2 = args.approach in BUG2_NAMES
    if bug2 == bool(args.run_dir):
        cli.fail(parser.prog, "give --run-dir RUN (a trained policy) or --approach bug2, or "
                              "--paper" if not bug2 else "--approach bug2 takes no --run-dir")
    return single(parser.prog, args, env, None if bug2 else args.run_dir[0])


def _step_arg(text: str) -> int | str:
    if text == CHOSEN:
        return text
    try:
        return cli.positive_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a checkpoint step or {CHOSEN!r}, got "
                                         f"{text!r}") from None


def _runs(run_dir: Path) -> dict[int | None, Path]:
    """{training seed: run} of a group's folder (train.py --seeds), else {None: run_dir}."""
    from uavjax import checkpoint

    seeds = checkpoint.group_seeds(run_dir)
    return {s: checkpoint.seed_dir(run_dir, s) for s in seeds} or {None: run_dir}


def _output(out: Path | None, run_dir: Path | None, group: bool, default: Path) -> Path:
    """Where one run's results go: --out (its seed<S>/ in there, for a group's run) or, without
    --out, `default`."""
    if out is None:
        return default
    return out / run_dir.name if group else out


def _step(prog: str, run_dir: Path, step: int | str | None) -> int | None:
    """--step for one run: N, None (its latest) or, for 'chosen', the step that its
    --choose wrote to RUN/choose-seed<S>/choose.json."""
    if step != CHOSEN:
        return step
    found = sorted(run_dir.glob("choose-seed*/choose.json"))
    if not found:
        cli.fail(prog, f"no checkpoint chosen in {run_dir}: run eval.py --run-dir {run_dir} "
                       "--choose first (without --out), or give --step N")
    if len(found) > 1:
        cli.fail(prog, f"{run_dir} holds choices on {len(found)} validation sets ("
                       f"{', '.join(p.parent.name for p in found)}): give --step N")
    try:
        chosen = json.loads(found[0].read_text())["chosen"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        cli.fail(prog, f"{found[0]} is unreadable ({type(err).__name__}: {err})")
    if not isinstance(chosen, int) or isinstance(chosen, bool) or chosen < 1:
        cli.fail(prog, f"{found[0]} is unreadable (chosen: {chosen!r}, not a step)")
    return chosen


def _load(prog: str, run_dir: Path, step: int | None = None):
    from uavjax import checkpoint
    from uavjax.policy import load_policy

    try:
        return load_policy(run_dir, step)
    except checkpoint.CheckpointError as err:
        cli.fail(prog, str(err))


def _evaluate(prog: str, env, args, policy=None, run_dir=None):
    from uavjax import checkpoint, protocol

    try:
        return protocol.evaluate(env, args.trials, args.seed, policy, run_dir)
    except checkpoint.CheckpointError as err:
        cli.fail(prog, str(err))


def single(prog: str, args, env_fields: dict, run_dir: Path | None) -> int:
    """One evaluation of BUG2 or a run; of each seed's run for a group's folder, and then
    their figures over the seeds."""
    from uavjax import protocol
    from uavjax.agents.config import APPROACHES, approach_of

    if args.approach is not None and args.approach not in BUG2_NAMES + tuple(APPROACHES):
        cli.fail(prog, f"unknown approach {args.approach!r}: choose bug2 or one of "
                       f"{', '.join(APPROACHES)}")
    if args.step is not None and run_dir is None:
        cli.fail(prog, "--step picks a checkpoint of --run-dir RUN")
    runs = {None: None} if run_dir is None else _runs(run_dir)
    group = None not in runs  # a group's folder (train.py --seeds): every seed's run
    if group and args.video:
        cli.fail(prog, f"--video films one run: give one seed's run, e.g. "
                       f"{next(iter(runs.values()))}")
    policies = {s: None if d is None else _load(prog, d, _step(prog, d, args.step))
                for s, d in runs.items()}
    policy = next(iter(policies.values()))
    if policy is not None and args.approach is not None:
        if approach_of(policy.config) != args.approach:
            cli.fail(prog, f"{run_dir} is a {approach_of(policy.config)} run, not "
                           f"{args.approach}")
    scenario = env_fields.get("scenario") or (policy.config.env.scenario if policy else 2)
    fields = {"task": "nav"} | env_fields | {"scenario": scenario}
    approach = approach_of(policy.config) if policy else protocol.BUG2
    base = f"{approach}-s{scenario}-{fields['task']}-seed{args.seed}"
    if fields.get("blocked_targets") is not None:
        base += f"-blocked{fields['blocked_targets']:g}"
    fmt = _video_format(prog, args) if args.video else None
    plan = []  # (run, policy, output folder, stem, extension of the video)
    for seed, d in runs.items():
        out = _output(args.out, d, group,
                      d / "eval" if d is not None else Path("runs") / protocol.BUG2)
        step = policies[seed].step if args.step is not None else None
        stem = base + ("" if step is None else f"-step{step}")
        names = [f"{stem}.{ext}" for ext in ("json", "csv") + (() if args.no_figure else
                                                                ("png",))]
        if scenario == "random" and not args.no_figure:
            names.append(f"{stem}-obstacles.png")
        cli.check_new_output(prog, out, "output folder", args.overwrite,
                             names + ([f"{stem}.{fmt}"] if fmt else []))
        plan.append((d, policies[seed], out, stem, fmt))
    if group:  # the figures over the seeds, in the group's own folder
        group_out = args.out or run_dir / "eval"
        group_stem = base + {None: "", CHOSEN: "-chosen"}.get(args.step, f"-step{args.step}")
        cli.check_new_output(prog, group_out, "output folder", args.overwrite,
                             [f"{group_stem}.json"])
    env = cli.make_env(prog, fields)
    if args.video:  # no GL context: one line now, not after the evaluation
        from uavjax import video

        try:
            video.check_renderer(env)
        except video.RenderError as err:
            cli.fail(prog, str(err))
    results = [_evaluate_one(prog, args, env, *entry) for entry in plan]
    if group:
        cell = protocol.Cell(results)
        print(protocol.over_seeds(cell))
        print(f"wrote {protocol.write_json(results, group_out / f'{group_stem}.json', [cell])}")
    return 0


def _video_format(prog: str, args) -> str:
    from uavjax import video

    if args.video_trials > args.trials:
        cli.fail(prog, f"--video-trials ({args.video_trials}) exceeds --trials "
                       f"({args.trials})")
    fmt = args.video_format or ("mp4" if video.mp4_available() else "gif")
    if fmt == "mp4" and not video.mp4_available():
        cli.fail(prog, 'mp4 videos need imageio-ffmpeg: pip install -e ".[video]" (or '
                       "--video-format gif)")
    return fmt


def _evaluate_one(prog: str, args, env, run_dir: Path | None, policy, out: Path, stem: str,
                  video_format: str | None):
    """One evaluation, printed and written to `out` as <stem>.json, .csv, figures (and
    video)."""
    from uavjax import plot, protocol

    result = _evaluate(prog, env, args, policy, run_dir)
    print(protocol.format_result(result))
    written = [protocol.write_json([result], out / f"{stem}.json"),
               protocol.write_trials(result, out / f"{stem}.csv", env.dt)]
    if not args.no_figure:
        written.append(plot.plot_trajectories(
            [(f"{result.approach}, scenario {result.scenario}, {result.task}", result.stats)],
            env.config, out / f"{stem}.png"))
        if result.scenario == "random":
            written.append(plot.plot_obstacle_success([result], out / f"{stem}-obstacles.png"))
    if video_format:
        written.append(_film(prog, env, args, policy, out / f"{stem}.{video_format}"))
    print("wrote " + ", ".join(str(p) for p in written), flush=True)
    return result


def _film(prog: str, env, args, policy, path: Path) -> Path:
    """The first --video-trials trials of the evaluation set, as flown in it."""
    import jax

    from uavjax import protocol, video

    fn, init = protocol.rollout_policy(env, policy)
    keys = jax.random.split(protocol.trial_key(args.seed), args.trials)[:args.video_trials]
    rec = video.record(env, fn, init, None if policy is None else policy.params, keys)
    try:
        return video.write_video(path, video.frames(env, rec), fps=2 / env.dt)
    except video.RenderError as err:
        cli.fail(prog, str(err))


def held_out(prog: str, args, env_fields: dict) -> int:
    """BUG2 and every --run-dir on the same held-out random worlds, side by side."""
    from uavjax import plot, protocol

    out = args.out or HELD_OUT
    cli.check_new_output(prog, out, "output folder", args.overwrite)
    env = cli.make_env(prog, {"task": "nav"} | env_fields)
    groups = {d: _runs(d) for d in args.run_dir}
    entries = [(None, None)] + [(_load(prog, r, _step(prog, r, args.step)), r)
                                for runs in groups.values() for r in runs.values()]
    results, stems = [], set()
    for policy, run_dir in entries:
        r = _evaluate(prog, env, args, policy, run_dir)
        m = r.metrics
        name = r.approach + ("" if run_dir is None else f" ({run_dir})")
        print(f"{name}: success {100 * m['success']:.0f} %, {m['n_collision']} collisions, "
              f"{m['n_timeout']} time-outs ({r.wall_s} s)", flush=True)
        stem = r.approach + ("" if r.train_seed is None else f"-seed{r.train_seed}")
        if stem in stems:  # two runs of one approach and seed: the folder tells them apart
            stem += f"-{run_dir.name}" + ("" if f"{stem}-{run_dir.name}" not in stems
                                           else f"-{len(stems)}")
        stems.add(stem)
        protocol.write_trials(r, out / "trials" / f"{stem}.csv", env.dt)
        results.append(r)
    flown = {r.run_dir: r for r in results}
    cells = {d: protocol.Cell([flown[str(r)] for r in runs.values()])  # the groups' folders
             for d, runs in groups.items() if None not in runs}
    protocol.write_json(results, out / "results.json", list(cells.values()) or None)
    table = protocol.held_out_table(results)
    table += "".join(f"\n{protocol.over_seeds(c)} (`{d}`)\n" for d, c in cells.items())
    (out / "held-out.md").write_text(
        f"Held-out random worlds: evaluation seed {args.seed}, {args.trials} trials (one world "
        f"each), wind {'on' if env.config.wind else 'off'}; `python eval.py --held-out` at "
        f"commit {protocol.commit()}.\n\n" + table)
    print(table)
    if not args.no_figure:
        panels = [(r.label, r.stats) for r in results]
        plot.plot_trajectories(panels, env.config, out / "worlds.png")
        plot.plot_obstacle_success(results, out / "obstacles.png")
    print(f"wrote {out / 'held-out.md'}, {out / 'results.json'}, trials/ and figures in {out}")
    return 0


def choose(prog: str, args, env_fields: dict) -> int:
    """Each kept checkpoint of the run (of every seed's run, for a group's folder) on the
    validation trials of three settings."""
    from uavjax import checkpoint, protocol

    runs = _runs(args.run_dir[0])  # a group's folder: a choice per seed<S>/ run
    group = None not in runs
    steps = {}
    for run_dir in runs.values():
        held = checkpoint.all_steps(run_dir)
        if not held:
            cli.fail(prog, str(checkpoint.no_checkpoint(run_dir)))
        steps[run_dir] = held[-args.last:] if args.last is not None else held
    folder = f"choose-seed{args.seed}"
    outs = {run_dir: _output(args.out, run_dir, group, run_dir / folder)
            for run_dir in runs.values()}
    for out in outs.values():
        cli.check_new_output(prog, out, "output folder", args.overwrite)
    envs = {name: cli.make_env(prog, {"task": "nav"} | env_fields | fields)
            for name, fields in protocol.CHOICE_SETTINGS.items()}
    chosen = {s: _choose_run(prog, args, envs, run_dir, steps[run_dir], outs[run_dir],
                             "" if s is None else f"seed {s} ")
              for s, run_dir in runs.items()}
    if group:
        print("chosen: " + ", ".join(f"seed {s} step {step}" for s, step in chosen.items()))
    return 0


def _choose_run(prog: str, args, envs: dict, run_dir: Path, steps: list[int], out: Path,
                tag: str) -> int:
    """--choose for one run: its chosen step, with choose.md, choose.json, trials/ in out
    (`tag` starts its progress lines: the seed, in a group)."""
    from uavjax import protocol

    results: dict[int, dict[str, protocol.Result]] = {}
    for step in steps:
        policy = _load(prog, run_dir, step)
        results[step] = {}
        for name, env in envs.items():
            r = _evaluate(prog, env, args, policy, run_dir)
            results[step][name] = r
            protocol.write_trials(r, out / "trials" / f"{name}-step{step}.csv", env.dt)
            print(f"{tag}step {step} {name}: success {100 * r.metrics['success']:.0f} %, "
                  f"{r.metrics['n_collision']} collisions ({r.wall_s} s)", flush=True)
    chosen = protocol.choose_step({s: tuple(r[n].metrics["success"] for n in envs)
                                   for s, r in results.items()})
    (out / "choose.json").write_text(json.dumps(
        {"run_dir": str(run_dir), "seed": args.seed, "trials": args.trials, "chosen": chosen,
         "rule": protocol.CHOICE_RULE, "commit": protocol.commit(),
         "steps": {str(s): {n: protocol.finite(r.metrics) for n, r in rs.items()}
                   for s, rs in results.items()}}, indent=1, allow_nan=False))
    table = protocol.choice_table(results, chosen)
    (out / "choose.md").write_text(
        f"Checkpoints of {run_dir} on the validation trials of seed {args.seed}, "
        f"{args.trials} per setting; `python eval.py --choose` at commit {protocol.commit()}."
        f"\n{protocol.CHOICE_RULE}\n\n" + table)
    print(table)
    print(f"chosen: step {chosen}; on the protocol's trials: python eval.py --run-dir "
          f"{run_dir} --step {chosen} --scenario 2 --task waypoint")
    print(f"wrote {out / 'choose.md'}, {out / 'choose.json'} and trials/ in {out}")
    return chosen


def paper(prog: str, args, env_fields: dict) -> int:
    from uavjax import checkpoint, plot, protocol
    from uavjax.agents.config import approach_of

    runs_root = args.runs or Path("runs")
    if not runs_root.is_dir() and (args.runs is not None or not args.run_dir):
        cli.fail(prog, f"runs folder not found: {runs_root} (train first, or name the runs "
                       "with --run-dir)")
    out = args.out or PAPER_OUT
    cli.check_new_output(prog, out, "output folder", args.overwrite)
    runs = protocol.find_runs(runs_root) if runs_root.is_dir() else {}
    given: dict[tuple[str, int], dict[int, Path]] = {}
    for run_dir in args.run_dir:
        try:
            cfg = checkpoint.read_config(run_dir)
        except checkpoint.CheckpointError as err:
            cli.fail(prog, str(err))
        seeds = given.setdefault((approach_of(cfg), cfg.env.scenario), {})
        if cfg.seed in seeds:
            cli.fail(prog, f"two runs of seed {cfg.seed} for {approach_of(cfg)} in scenario "
                           f"{cfg.env.scenario}: {seeds[cfg.seed]} and {run_dir}")
        seeds[cfg.seed] = run_dir
    runs.update({key: [seeds[s] for s in sorted(seeds)] for key, seeds in given.items()})
    policies = {}
    for (approach, scenario), run_dirs in sorted(runs.items()):
        if scenario in args.scenarios:
            policies[(approach, scenario)] = [_load(prog, d) for d in run_dirs]
            for d in run_dirs:
                print(f"{approach:9s} scenario {scenario}: {d} (checkpoint step "
                      f"{checkpoint.latest_step(d)})")
    results: dict[tuple[int, str, str], protocol.Cell | None] = {}
    written: set[Path] = set()
    for task in args.tasks:
        for scenario in args.scenarios:
            env = cli.make_env(prog, env_fields | {"scenario": scenario, "task": task})
            panels = []
            for approach in protocol.ORDER:
                key = (approach, scenario)
                if approach != protocol.BUG2 and key not in policies:
                    print(f"scenario {scenario} {task:8s} {approach:9s}: no run found, skipped")
                    results[(scenario, task, approach)] = None
                    continue
                pairs = (zip(policies[key], runs[key]) if approach != protocol.BUG2
                         else [(None, None)])
                cell = protocol.Cell([_evaluate(prog, env, args, p, d) for p, d in pairs])
                results[(scenario, task, approach)] = cell
                for r in cell.results:
                    m = r.metrics
                    seed = "" if r.train_seed is None else f" seed {r.train_seed}"
                    print(f"scenario {scenario} {task:8s} {approach:9s}{seed}: success "
                          f"{100 * m['success']:3.0f} %, waypoints {m['waypoint_pct']:5.1f} %, "
                          f"time {m['time_all']:6.1f} s, {m['n_collision']} collisions, "
                          f"{m['n_timeout']} time-outs ({r.wall_s} s)", flush=True)
                    name = f"{approach}-s{scenario}-{task}" + (
                        "" if r.train_seed is None else f"-seed{r.train_seed}")
                    written.add(protocol.write_trials(r, out / "trials" / f"{name}.csv", env.dt))
                r = cell.first
                seed = "" if r.train_seed is None else f" (seed {r.train_seed})"
                panels.append((f"{approach}{seed}: {100 * r.metrics['success']:.0f} % success",
                               r.stats))
            if panels and not args.no_figure:
                written.add(plot.plot_trajectories(
                    panels, env.config, out / f"trajectories-s{scenario}-{task}.png"))
    cells = [c for c in results.values() if c is not None]
    protocol.write_json([r for c in cells for r in c.results], out / "results.json", cells)
    tables = protocol.markdown_tables(results)
    wind = env_fields.get("wind", True)
    (out / "tables.md").write_text(
        f"Evaluation seed {args.seed}, {args.trials} trials per approach and setting, wind "
        f"{'on' if wind else 'off'}; `python eval.py --paper` at commit "
        f"{protocol.commit()}.\n\n" + tables)
    if args.overwrite:  # the earlier sweep's trials and figures that this one did not replace
        for old in {*out.glob("trials/*.csv"), *out.glob("trajectories-*.png")} - written:
            old.unlink()
    print(tables)
    print(f"wrote {out / 'tables.md'}, {out / 'results.json'}, trials/ and figures in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
