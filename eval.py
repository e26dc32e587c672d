"""Evaluate trained policies and BUG2 with the paper's protocol (SPEC section 6).

    python eval.py --run-dir runs/3DDC-D-s2-nav [--scenario 2] [--task waypoint] [--trials 100]
    python eval.py --approach bug2 [--scenario 2] [--task nav]
    python eval.py --paper [--runs runs] [--run-dir DIR ...] [--out docs/paper]

All trials of an approach are one jitted batched rollout, and every approach sees the same
seeded targets and wind (--seed picks the set). One evaluation prints its table and writes
<stem>.json (summary), <stem>.csv (one row per trial) and <stem>.png (the trajectories) to
--out (default: the run's eval/ folder, or runs/3DBUG2/ for BUG2). --paper runs the whole
sweep, 2 scenarios x 2 tasks x 5 approaches (an agent per scenario, flown on both tasks, as
in the paper), with the run of each (approach, scenario) given by --run-dir or found under
--runs (the one trained longest), and writes tables.md (the paper's Tables 1 and 2, ours
beside theirs), results.json, trials/*.csv and one trajectory figure per setting.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from uavjax import cli

BUG2_NAMES = ("bug2", "3DBUG2")


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="eval.py", description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run-dir", action="append", default=[], type=Path,
                        help="a training run (with --paper: may repeat)")
    parser.add_argument("--approach", default=None,
                        help="bug2 (or 3DBUG2); with --run-dir, a check of the run's approach")
    parser.add_argument("--trials", type=cli.positive_int, default=100, help="default 100")
    parser.add_argument("--episode-length", type=cli.positive_int, default=None,
                        help="time limit in control steps (default: the task's, 500 or 2000)")
    parser.add_argument("--out", type=Path, default=None, help="output folder")
    parser.add_argument("--no-figure", action="store_true", help="skip the trajectory PNGs")
    parser.add_argument("--paper", action="store_true", help="the whole sweep of the paper")
    parser.add_argument("--runs", type=Path, default=Path("runs"),
                        help="--paper: folder searched for runs (default runs)")
    parser.add_argument("--scenarios", type=int, nargs="+", choices=(1, 2), default=(1, 2),
                        help="--paper: scenarios to sweep (default 1 2)")
    parser.add_argument("--tasks", nargs="+", choices=("nav", "waypoint"),
                        default=("nav", "waypoint"), help="--paper: tasks (default both)")
    # Unset: the run's scenario (2 for BUG2), nav, seed 0.
    cli.add_env_arguments(parser, defaults=False, show_defaults=False)
    args = parser.parse_args(argv)
    seed = 0 if args.seed is None else args.seed
    for run_dir in args.run_dir:
        if not run_dir.is_dir():
            cli.fail(parser.prog, f"run directory not found: {run_dir}")
    if args.paper:
        if args.scenario is not None or args.task is not None or args.approach is not None:
            cli.fail(parser.prog, "--paper sweeps every approach: use --scenarios and --tasks "
                                  "instead of --scenario, --task and --approach")
        return paper(parser.prog, args, seed)
    if len(args.run_dir) > 1:
        cli.fail(parser.prog, "one --run-dir at a time (or --paper for a sweep)")
    bug2 = args.approach in BUG2_NAMES
    if bug2 == bool(args.run_dir):
        cli.fail(parser.prog, "give --run-dir RUN (a trained policy) or --approach bug2, or "
                              "--paper" if not bug2 else "--approach bug2 takes no --run-dir")
    return single(parser.prog, args, seed, None if bug2 else args.run_dir[0])


def _load(prog: str, run_dir: Path):
    from uavjax import checkpoint
    from uavjax.policy import load_policy

    try:
        return load_policy(run_dir)
    except checkpoint.CheckpointError as err:
        cli.fail(prog, str(err))


def _evaluate(prog: str, env, args, seed: int, policy=None, run_dir=None):
    from uavjax import checkpoint, sweep

    try:
        return sweep.evaluate(env, args.trials, seed, policy, run_dir)
    except checkpoint.CheckpointError as err:
        cli.fail(prog, str(err))


def single(prog: str, args, seed: int, run_dir: Path | None) -> int:
    from uavjax import plot, sweep

    policy = None if run_dir is None else _load(prog, run_dir)
    if policy is not None and args.approach is not None:
        if args.approach not in cli.APPROACHES:
            cli.fail(prog, f"unknown approach {args.approach!r}: choose bug2 or one of "
                           f"{', '.join(cli.APPROACHES)}")
        if sweep.approach_of(policy.config) != args.approach:
            cli.fail(prog, f"{run_dir} is a {sweep.approach_of(policy.config)} run, not "
                           f"{args.approach}")
    scenario = args.scenario or (policy.config.scenario if policy is not None else 2)
    env = cli.make_env(prog, args, scenario=scenario, task=args.task or "nav",
                       episode_length=args.episode_length)
    result = _evaluate(prog, env, args, seed, policy, run_dir)
    print(sweep.format_result(result))
    out = args.out or (run_dir / "eval" if run_dir is not None else Path("runs") / sweep.BUG2)
    stem = f"{result.approach}-s{result.scenario}-{result.task}-seed{seed}"
    written = [sweep.write_json([result], out / f"{stem}.json"),
               sweep.write_trials(result, out / f"{stem}.csv", env.dt)]
    if not args.no_figure:
        written.append(plot.plot_trajectories(
            [(f"{result.approach}, scenario {scenario}, {result.task}", result.stats)],
            env.config, out / f"{stem}.png"))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def paper(prog: str, args, seed: int) -> int:
    from uavjax import checkpoint, plot, sweep

    runs = sweep.find_runs(args.runs) if args.runs.is_dir() else {}
    given: dict[tuple[str, int], Path] = {}
    for run_dir in args.run_dir:
        try:
            cfg = checkpoint.read_config(run_dir)
        except checkpoint.CheckpointError as err:
            cli.fail(prog, str(err))
        key = (sweep.approach_of(cfg), cfg.scenario)
        if key in given:
            cli.fail(prog, f"two runs for {key[0]} in scenario {key[1]}: {given[key]} and "
                           f"{run_dir}")
        given[key] = run_dir
    runs.update(given)
    policies = {}
    for (approach, scenario), run_dir in sorted(runs.items()):
        if scenario in args.scenarios:
            policies[(approach, scenario)] = _load(prog, run_dir)
            print(f"{approach:9s} scenario {scenario}: {run_dir} (checkpoint step "
                  f"{checkpoint.latest_step(run_dir)})")
    out = args.out or Path("docs") / "paper"
    results: dict[tuple[int, str, str], sweep.Result | None] = {}
    for task in args.tasks:
        for scenario in args.scenarios:
            env = cli.make_env(prog, args, scenario=scenario, task=task,
                               episode_length=args.episode_length)
            panels = []
            for approach in sweep.ORDER:
                key = (approach, scenario)
                if approach != sweep.BUG2 and key not in policies:
                    print(f"scenario {scenario} {task:8s} {approach:9s}: no run found, skipped")
                    results[(scenario, task, approach)] = None
                    continue
                r = _evaluate(prog, env, args, seed, policies.get(key), runs.get(key))
                results[(scenario, task, approach)] = r
                m = r.metrics
                print(f"scenario {scenario} {task:8s} {approach:9s}: success "
                      f"{100 * m['success']:3.0f} %, waypoints {m['waypoint_pct']:5.1f} %, "
                      f"time {m['time_all']:6.1f} s, {m['n_collision']} collisions, "
                      f"{m['n_timeout']} time-outs ({r.wall_s} s)", flush=True)
                sweep.write_trials(r, out / "trials" / f"{approach}-s{scenario}-{task}.csv",
                                   env.dt)
                panels.append((f"{approach}: {100 * m['success']:.0f} % success", r.stats))
            if panels and not args.no_figure:
                plot.plot_trajectories(panels, env.config,
                                       out / f"trajectories-s{scenario}-{task}.png")
    done = [r for r in results.values() if r is not None]
    sweep.write_json(done, out / "results.json")
    tables = sweep.markdown_tables(results)
    (out / "tables.md").write_text(
        f"Evaluation seed {seed}, {args.trials} trials per approach and setting, wind "
        f"{'off' if args.no_wind else 'on'}; `python eval.py --paper` at commit "
        f"{sweep.commit()}.\n\n" + tables)
    print(tables)
    print(f"wrote {out / 'tables.md'}, {out / 'results.json'}, trials/ and figures in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
