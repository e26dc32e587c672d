"""What `eval.py` does once its arguments are parsed: its modes as library functions.

- `single`: one evaluation of a run (or of BUG2, `run_dir=None`), printed and written as
  <stem>.json / .csv / .png (and a video with `video`);
- `group`: every seed<S>/ run of a group's folder (train.py --seeds), then the figures over
  the seeds (mean and 95 % interval);
- `held_out`: BUG2 and runs side by side on the same held-out random worlds;
- `choose`: each kept checkpoint of a run on a validation set of trials, and the chosen one;
- `paper`: the paper's sweep, its Tables 1 and 2 over training seeds;
- `robustness`: BUG2 and runs against each sensor fault and vehicle factor over a grid.

Every approach of a setting flies the same seeded trials (uavjax.protocol). Nothing already
written is replaced unless `overwrite`; bad input raises a one-line UsageError.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

import uavjax.envs as envs
from uavjax import checkpoint, paths, plot, protocol, report, zoo
from uavjax.agents.config import approach_of
from uavjax.envs import dynamics, faults, variation
from uavjax.errors import UsageError
from uavjax.policy import Policy, load_policy

BUG2_OUT = Path("runs") / protocol.BUG2
PAPER_OUT = Path("runs") / "paper"
HELD_OUT = Path("runs") / "held-out"
CHOSEN = "chosen"  # step="chosen": the checkpoint that the run's `choose` chose


@dataclasses.dataclass(frozen=True)
class Options:
    """What every mode takes: the trial set and where its results go."""

    trials: int = 100
    seed: int = 0
    """The trial set's seed: targets and wind (uavjax.protocol.trial_key)."""
    out: Path | None = None
    """Output folder (None: the mode's default)."""
    overwrite: bool = False
    figure: bool = True


@dataclasses.dataclass(frozen=True)
class Video:
    """`single`'s video of the first trials (uavjax.video)."""

    trials: int = 3
    format: str | None = None
    """mp4 or gif; None: mp4 where imageio-ffmpeg is installed, else gif."""


def make_env(fields: dict[str, Any]) -> envs.UAVNavEnv:
    """The UAVNavEnv that an evaluation flies on these EnvConfig fields (a bad value:
    UsageError): in random worlds, the held-out ones (never a layout training could draw)."""
    if fields.get("scenario") == "random":
        fields = fields | {"held_out_worlds": True}
    return envs.UAVNavEnv(envs.EnvConfig(**fields))


def runs_of(run_dir: Path) -> dict[int | None, Path]:
    """{training seed: run} of a group's folder (train.py --seeds), else {None: run_dir}."""
    seeds = checkpoint.group_seeds(run_dir)
    return {s: checkpoint.seed_dir(run_dir, s) for s in seeds} or {None: run_dir}


def chosen_step(run_dir: Path) -> int:
    """The step that `choose` wrote to RUN/choose-seed<S>/choose.json."""
    found = sorted(Path(run_dir).glob("choose-seed*/choose.json"))
    if not found:
        raise UsageError(f"no checkpoint chosen in {run_dir}: run eval.py --run-dir {run_dir} "
                         "--choose first (without --out), or give --step N")
    if len(found) > 1:
        raise UsageError(f"{run_dir} holds choices on {len(found)} validation sets ("
                         f"{', '.join(p.parent.name for p in found)}): give --step N")
    try:
        chosen = json.loads(found[0].read_text())["chosen"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise UsageError(f"{found[0]} is unreadable ({type(err).__name__}: {err})") from None
    if not isinstance(chosen, int) or isinstance(chosen, bool) or chosen < 1:
        raise UsageError(f"{found[0]} is unreadable (chosen: {chosen!r}, not a step)")
    return chosen


def load(run_dir: Path, step: int | str | None = None) -> Policy:
    """The run's policy at `step`: N, None (its latest) or "chosen" (`chosen_step`)."""
    return load_policy(run_dir, chosen_step(run_dir) if step == CHOSEN else step)


def _output(out: Path | None, run_dir: Path | None, group: bool, default: Path) -> Path:
    """Where one run's results go: `out` (its seed<S>/ in there, for a group's run), else
    `default`."""
    if out is None:
        return default
    return out / run_dir.name if group else out


# single and group ---------------------------------------------------------------------------
def single(run_dir: Path | None, env_fields: dict, opts: Options, step: int | str | None = None,
           approach: str | None = None, video: Video | None = None) -> protocol.Result:
    """One evaluation of the run in `run_dir` (BUG2 where None) on `env_fields` (unset: the
    run's scenario, or 2 for BUG2; nav), printed and written to `opts.out` (default: the
    run's eval/ folder, runs/3DBUG2/ for BUG2). `approach`: a check of the run's approach."""
    if step is not None and run_dir is None:
        raise UsageError("--step picks a checkpoint of --run-dir RUN")
    if run_dir is not None and checkpoint.group_seeds(run_dir) and \
            checkpoint.latest_step(run_dir) is None:
        if video is not None:
            raise UsageError(f"--video films one run: give one seed's run, e.g. "
                             f"{next(iter(runs_of(run_dir).values()))}")
        raise UsageError(f"{run_dir} holds a group of seeds: evaluate it with `group`")
    return _evaluate_runs({None: run_dir}, env_fields, opts, step, approach, video)[0]


def group(group_dir: Path, env_fields: dict, opts: Options, step: int | str | None = None,
          approach: str | None = None) -> protocol.Cell:
    """Every seed<S>/ run of a group's folder evaluated as `single` (outputs in each run's
    eval/, or opts.out/seed<S>), then the figures over the seeds, printed and written to
    the group's eval/<stem>.json (or opts.out)."""
    runs = runs_of(group_dir)
    if None in runs:
        raise UsageError(f"{group_dir} holds no group of seeds (no seed<S>/ runs)")
    results = _evaluate_runs(runs, env_fields, opts, step, approach, None, group_dir)
    return protocol.Cell(results)


def _evaluate_runs(runs: dict[int | None, Path | None], env_fields: dict, opts: Options,
                   step, approach: str | None, video: Video | None,
                   group_dir: Path | None = None) -> list[protocol.Result]:
    policies = {s: None if d is None else load(d, step) for s, d in runs.items()}
    policy = next(iter(policies.values()))
    if policy is not None and approach is not None and approach_of(policy.config) != approach:
        where = group_dir or next(iter(runs.values()))
        raise UsageError(f"{where} is a {approach_of(policy.config)} run, not {approach}")
    scenario = env_fields.get("scenario") or (policy.config.env.scenario if policy else 2)
    fields = {"task": "nav"} | env_fields | {"scenario": scenario}
    name = approach_of(policy.config) if policy else protocol.BUG2
    base = f"{name}-s{scenario}-{fields['task']}-seed{opts.seed}"
    if fields.get("blocked_targets") is not None:
        base += f"-blocked{fields['blocked_targets']:g}"
    base += faults.label(fields)
    fmt = _video_format(video, opts.trials) if video else None
    plan = []  # (run, policy, output folder, stem)
    for seed, d in runs.items():
        out = _output(opts.out, d, group_dir is not None,
                      zoo.eval_dir(d) if d is not None else BUG2_OUT)
        stem = base + ("" if step is None else f"-step{policies[seed].step}")
        names = [f"{stem}.{ext}" for ext in ("json", "csv") + (("png",) if opts.figure
                                                                else ())]
        if scenario == "random" and opts.figure:
            names.append(f"{stem}-obstacles.png")
        paths.check_new_output(out, opts.overwrite, names + ([f"{stem}.{fmt}"] if fmt else []))
        plan.append((d, policies[seed], out, stem))
    if group_dir is not None:  # the figures over the seeds, in the group's own folder
        group_out = opts.out or group_dir / "eval"
        group_stem = base + {None: "", CHOSEN: "-chosen"}.get(step, f"-step{step}")
        paths.check_new_output(group_out, opts.overwrite, [f"{group_stem}.json"])
    env = make_env(fields)
    if video is not None:  # no GL context: one line now, not after the evaluation
        from uavjax import video as video_lib

        video_lib.check_renderer(env)
    results = []
    for d, p, out, stem in plan:
        result = _evaluate_one(env, opts, p, d, out, stem)
        if fmt:
            path = film(env, p, opts.trials, opts.seed, video.trials, out / f"{stem}.{fmt}")
            print(f"wrote {path}", flush=True)
        results.append(result)
    if group_dir is not None:
        cell = protocol.Cell(results)
        print(report.over_seeds(cell))
        print(f"wrote {protocol.write_json(results, group_out / f'{group_stem}.json', [cell])}")
    return results


def _video_format(video: Video, trials: int) -> str:
    from uavjax import video as video_lib

    if video.trials > trials:
        raise UsageError(f"--video-trials ({video.trials}) exceeds --trials ({trials})")
    fmt = video.format or ("mp4" if video_lib.mp4_available() else "gif")
    if fmt == "mp4" and not video_lib.mp4_available():
        raise UsageError('mp4 videos need imageio-ffmpeg: pip install -e ".[video]" (or '
                         "--video-format gif)")
    return fmt


def _evaluate_one(env, opts: Options, policy: Policy | None, run_dir: Path | None, out: Path,
                  stem: str) -> protocol.Result:
    """One evaluation, printed and written to `out` as <stem>.json, .csv and figures."""
    result = protocol.evaluate(env, opts.trials, opts.seed, policy, run_dir)
    print(report.format_result(result))
    written = [protocol.write_json([result], out / f"{stem}.json"),
               protocol.write_trials(result, out / f"{stem}.csv", env.dt)]
    if opts.figure:
        written.append(plot.plot_trajectories(
            [(f"{result.approach}, scenario {result.scenario}, {result.task}", result.stats)],
            env.config, out / f"{stem}.png"))
        if result.scenario == "random":
            written.append(plot.plot_obstacle_success([result], out / f"{stem}-obstacles.png"))
    print("wrote " + ", ".join(str(p) for p in written), flush=True)
    return result


def film(env, policy: Policy | None, trials: int, seed: int, count: int, path: Path) -> Path:
    """A video of the first `count` of the evaluation's `trials` trials of `seed`, as flown
    in it (BUG2 where `policy` is None)."""
    from uavjax import video

    flight, fn, init = protocol.stepped(env, trials, policy)  # the evaluation's programs
    rec = video.record(flight, fn, init, protocol.params_of(env, policy),
                       protocol.trial_key(seed), count, variation.values(env.config))
    return video.write_video(path, video.frames(env, rec), fps=2 / env.dt)


# held-out worlds ------------------------------------------------------------------------------
def held_out(run_dirs: list[Path], env_fields: dict, opts: Options,
             step: int | str | None = None) -> list[protocol.Result]:
    """BUG2 and every run of `run_dirs` (each seed's, for a group's folder) on the same
    held-out random worlds; held-out.md, results.json, trials/ and figures in opts.out
    (default runs/held-out)."""
    if isinstance(step, int) and len(run_dirs) != 1:
        raise UsageError("--step N picks a checkpoint of one --run-dir (--step chosen: each "
                         "run's chosen one)")
    out = opts.out or HELD_OUT
    paths.check_new_output(out, opts.overwrite)
    env = make_env({"task": "nav"} | env_fields | {"scenario": "random"})
    groups = {d: runs_of(d) for d in run_dirs}
    entries = [(None, None)] + [(load(r, step), r) for runs in groups.values()
                                for r in runs.values()]
    results, stems = [], set()
    for (_, run_dir), r in zip(entries, protocol.evaluate_all(env, opts.trials, opts.seed,
                                                              entries)):
        m = r.metrics
        name = r.approach + ("" if run_dir is None else f" ({zoo.shown(run_dir)})")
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
    table = report.held_out_table(results)
    table += "".join(f"\n{report.over_seeds(c)} (`{d}`)\n" for d, c in cells.items())
    (out / "held-out.md").write_text(
        f"Held-out random worlds: evaluation seed {opts.seed}, {opts.trials} trials (one "
        f"world each), wind {'on' if env.config.wind else 'off'}; `python eval.py "
        f"--held-out` at commit {protocol.commit()}.\n\n" + table)
    print(table)
    if opts.figure:
        plot.plot_trajectories([(r.label, r.stats) for r in results], env.config,
                               out / "worlds.png")
        plot.plot_obstacle_success(results, out / "obstacles.png")
    print(f"wrote {out / 'held-out.md'}, {out / 'results.json'}, trials/ and figures in {out}")
    return results


# robustness ---------------------------------------------------------------------------------
# The robustness grids: each factor's values, its first the nominal. A sensor fault's value
# is its EnvConfig field's (uavjax.envs.faults); a vehicle factor's v is the range (v, v)
# of its field (uavjax.envs.dynamics); "combined" f sets every factor of COMBINED at the
# fraction f of the way from the nominal to its extreme there.
ROBUSTNESS = {
    "lidar_noise_std": (0.0, 0.02, 0.05, 0.1, 0.2),
    "lidar_bias": (0.0, -0.2, -0.1, 0.1, 0.2),
    "beam_dropout": (0.0, 0.05, 0.1, 0.2, 0.4),
    "target_noise_std": (0.0, 0.1, 0.2, 0.5, 1.0),
    "velocity_noise_std": (0.0, 0.05, 0.1, 0.2),
    "mass_scale": (1.0, 0.7, 0.85, 1.15, 1.3),
    "inertia_scale": (1.0, 0.7, 1.5),
    "com_offset": (0.0, 0.01, 0.03),
    "motor_scale": (1.0, 0.9, 0.8, 0.7),
    "rotor_tau": (0.0, 0.02, 0.05, 0.1),
    "drag_scale": (1.0, 0.5, 1.5),
    "vel_gain_scale": (1.0, 0.7, 1.3),
    "latency": (0, 1, 2, 4, 10),
    "wind_sigma_scale": (1.0, 2.0, 4.0),
    "combined": (0.0, 0.5, 1.0),
}
COMBINED = {"mass_scale": 1.3, "motor_scale": 0.8, "lidar_noise_std": 0.05,
            "beam_dropout": 0.1, "latency": 4}
UNITS = {"lidar_noise_std": "m", "lidar_bias": "m", "beam_dropout": "", "target_noise_std": "m",
         "velocity_noise_std": "m/s", "com_offset": "m", "rotor_tau": "s",
         "latency": "x 10 ms", "combined": "of the extremes"}


def setting(factor: str, value: float) -> dict:
    """The EnvConfig fields of one robustness grid point."""
    if factor == "combined":
        out = {}
        for name, extreme in COMBINED.items():
            nominal = dynamics.RANGES.get(name, (0.0,))[0]
            out |= setting(name, nominal + value * (extreme - nominal))
        return out
    if factor == "latency":
        return {factor: (round(value), round(value))}
    if factor in dynamics.RANGES:
        return {factor: (value, value)}
    return {factor: value}


ROBUSTNESS_OUT = Path("runs") / "robustness"


def robustness(run_dirs: list[Path], env_fields: dict, opts: Options,
               factors: tuple[str, ...] | None = None, step: int | str | None = None,
               grid: dict[str, tuple[float, ...]] | None = None) -> list[dict]:
    """BUG2 and every run of `run_dirs` (each seed's, for a group's folder) on the same
    trials with each factor of `factors` (default all of `grid`, default ROBUSTNESS)
    swept over its grid, one at a time, the others off; the nominal setting flown once.
    Writes robustness.md, results.json (a row per factor, value and run: success with its
    95 % Wilson interval, collision and time-out rates) and robustness.png (success against
    each factor, one curve per run) to opts.out (default runs/robustness). Returns the
    rows."""
    grid = grid or ROBUSTNESS
    factors = tuple(factors or grid)
    unknown = [f for f in factors if f not in grid]
    if unknown:
        raise UsageError(f"unknown robustness factor(s) {', '.join(unknown)}: choose from "
                         f"{', '.join(grid)}")
    out = opts.out or ROBUSTNESS_OUT
    paths.check_new_output(out, opts.overwrite)
    runs = [r for d in run_dirs for r in runs_of(d).values()]
    entries = [(None, None)] + [(load(r, step), r) for r in runs]
    scenario = env_fields.get("scenario") or (entries[1][0].config.env.scenario
                                              if len(entries) > 1 else 2)
    base = {"task": "nav"} | env_fields | {"scenario": scenario}
    nominal = None
    rows = []
    for factor in factors:
        for value in grid[factor]:
            if value == grid[factor][0] and nominal is not None:
                results = nominal
            else:
                env = make_env(base | setting(factor, value))
                results = protocol.evaluate_all(env, opts.trials, opts.seed, entries)
                if value == grid[factor][0]:
                    nominal = results
            for r in results:
                m = r.metrics
                low, high = plot.wilson_interval(np.array([m["success"]]),
                                                 np.array([r.trials]))
                rows.append({"factor": factor, "value": value, "approach": r.approach,
                             "label": r.label, "run_dir": r.run_dir,
                             "train_seed": r.train_seed, "success": m["success"],
                             "success_low": float(low[0]), "success_high": float(high[0]),
                             "collision": m["collision"], "timeout": m["timeout"],
                             "time_all": m["time_all"]})
                print(f"{factor} {value:g}: {r.label}: success {100 * m['success']:.0f} %, "
                      f"{m['n_collision']} collisions, {m['n_timeout']} time-outs",
                      flush=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(
        {"scenario": scenario, "task": base["task"], "trials": opts.trials,
         "seed": opts.seed, "commit": protocol.commit(), "grid": {f: grid[f] for f in factors},
         "rows": [protocol.finite(r) for r in rows]}, indent=1, allow_nan=False))
    table = report.robustness_table(rows, UNITS)
    (out / "robustness.md").write_text(
        f"Sensor faults and vehicle factors, one at a time: scenario {scenario}, "
        f"{base['task']}, evaluation seed {opts.seed}, {opts.trials} trials per point (the "
        f"same trials at every point), "
        f"success % [95 % Wilson interval]; `python eval.py --robustness` at commit "
        f"{protocol.commit()}.\n\n" + table)
    print(table)
    if opts.figure:
        plot.plot_robustness(rows, factors, UNITS, out / "robustness.png")
    print(f"wrote {out / 'robustness.md'}, {out / 'results.json'}"
          + (f", {out / 'robustness.png'}" if opts.figure else ""))
    return rows


# choosing a checkpoint ------------------------------------------------------------------------
def choose(run_dir: Path, env_fields: dict, opts: Options, last: int | None = None
           ) -> dict[int | None, int]:
    """Each kept checkpoint of the run (the last `last`; of every seed's run, for a group's
    folder) on the validation trials of opts.seed in the settings of
    protocol.CHOICE_SETTINGS; choose.md, choose.json and trials/ in RUN/choose-seed<S>/ (or
    opts.out, opts.out/seed<S> for a group). {training seed (None: one run): chosen step}."""
    if opts.seed == 0:
        raise UsageError("--choose on seed 0 would choose on the protocol's own trials: give "
                         "another --seed (default 1)")
    runs = runs_of(run_dir)
    is_group = None not in runs
    steps = {}
    for d in runs.values():
        held = checkpoint.all_steps(d)
        if not held:
            raise checkpoint.no_checkpoint(d)
        steps[d] = held[-last:] if last is not None else held
    outs = {d: _output(opts.out, d, is_group, d / f"choose-seed{opts.seed}")
            for d in runs.values()}
    for out in outs.values():
        paths.check_new_output(out, opts.overwrite)
    settings = {name: make_env({"task": "nav"} | env_fields | fields)
                for name, fields in protocol.CHOICE_SETTINGS.items()}
    chosen = {s: _choose_run(settings, opts, d, steps[d], outs[d],
                             "" if s is None else f"seed {s} ")
              for s, d in runs.items()}
    if is_group:
        print("chosen: " + ", ".join(f"seed {s} step {step}" for s, step in chosen.items()))
    return chosen


def _choose_run(settings: dict, opts: Options, run_dir: Path, steps: list[int], out: Path,
                tag: str) -> int:
    """`choose` for one run: its chosen step (`tag` starts its progress lines)."""
    results: dict[int, dict[str, protocol.Result]] = {}
    for step in steps:
        policy = load_policy(run_dir, step)
        results[step] = {}
        for name, env in settings.items():
            r = protocol.evaluate(env, opts.trials, opts.seed, policy, run_dir)
            results[step][name] = r
            protocol.write_trials(r, out / "trials" / f"{name}-step{step}.csv", env.dt)
            print(f"{tag}step {step} {name}: success {100 * r.metrics['success']:.0f} %, "
                  f"{r.metrics['n_collision']} collisions ({r.wall_s} s)", flush=True)
    chosen = protocol.choose_step({s: tuple(r[n].metrics["success"] for n in settings)
                                   for s, r in results.items()})
    (out / "choose.json").write_text(json.dumps(
        {"run_dir": str(run_dir), "seed": opts.seed, "trials": opts.trials, "chosen": chosen,
         "rule": protocol.CHOICE_RULE, "commit": protocol.commit(),
         "steps": {str(s): {n: protocol.finite(r.metrics) for n, r in rs.items()}
                   for s, rs in results.items()}}, indent=1, allow_nan=False))
    table = report.choice_table(results, chosen)
    (out / "choose.md").write_text(
        f"Checkpoints of {run_dir} on the validation trials of seed {opts.seed}, "
        f"{opts.trials} per setting; `python eval.py --choose` at commit {protocol.commit()}."
        f"\n{protocol.CHOICE_RULE}\n\n" + table)
    print(table)
    print(f"chosen: step {chosen}; on the protocol's trials: python eval.py --run-dir "
          f"{run_dir} --step {chosen} --scenario 2 --task waypoint")
    print(f"wrote {out / 'choose.md'}, {out / 'choose.json'} and trials/ in {out}")
    return chosen


# the paper's sweep ----------------------------------------------------------------------------
def paper(run_dirs: list[Path], runs_root: Path | None, env_fields: dict, opts: Options,
          scenarios=(1, 2), tasks=("nav", "waypoint"), search: bool = True
          ) -> dict[tuple[int, str, str], protocol.Cell | None]:
    """The paper's sweep: every approach (the runs of `run_dirs`, and with `search` those
    found under `runs_root`, default runs/) on every (scenario, task), BUG2 beside them;
    tables.md, results.json, trials/ and one trajectory figure per setting in opts.out
    (default runs/paper). Returns {(scenario, task, approach): cell, None where not
    trained}."""
    root = runs_root or Path("runs")
    if search and not root.is_dir() and (runs_root is not None or not run_dirs):
        raise UsageError(f"runs folder not found: {root} (train first, or name the runs "
                         "with --run-dir)")
    out = opts.out or PAPER_OUT
    paths.check_new_output(out, opts.overwrite)
    runs = protocol.find_runs(root) if search and root.is_dir() else {}
    given: dict[tuple[str, int], dict[int, Path]] = {}
    for run_dir in run_dirs:
        cfg = checkpoint.read_config(run_dir)
        seeds = given.setdefault((approach_of(cfg), cfg.env.scenario), {})
        if cfg.seed in seeds:
            raise UsageError(f"two runs of seed {cfg.seed} for {approach_of(cfg)} in scenario "
                             f"{cfg.env.scenario}: {seeds[cfg.seed]} and {run_dir}")
        seeds[cfg.seed] = run_dir
    runs.update({key: [seeds[s] for s in sorted(seeds)] for key, seeds in given.items()})
    policies = {}
    for (approach, scenario), dirs in sorted(runs.items()):
        if scenario in scenarios:
            policies[(approach, scenario)] = [load_policy(d) for d in dirs]
            for d, p in zip(dirs, policies[(approach, scenario)]):
                print(f"{approach:9s} scenario {scenario}: {d} (checkpoint step {p.step})")
    results: dict[tuple[int, str, str], protocol.Cell | None] = {}
    written: set[Path] = set()
    settings = {(task, scenario): make_env(env_fields | {"scenario": scenario, "task": task})
                for task in tasks for scenario in scenarios}
    entries = {(approach, scenario): list(zip(policies[(approach, scenario)],
                                              runs[(approach, scenario)]))
               for approach, scenario in policies}
    entries |= {(protocol.BUG2, scenario): [(None, None)] for scenario in scenarios}
    protocol.compile_ahead([(env, opts.trials, entries[(approach, scenario)])
                            for (_, scenario), env in settings.items()
                            for approach in protocol.ORDER if (approach, scenario) in entries])
    for (task, scenario), env in settings.items():
        # every approach's flights of the setting in one pool, so that none waits on another's
        pooled = iter(protocol.evaluate_all(env, opts.trials, opts.seed, [
            e for a in protocol.ORDER for e in entries.get((a, scenario), [])]))
        panels = []
        for approach in protocol.ORDER:
            key = (approach, scenario)
            if key not in entries:
                print(f"scenario {scenario} {task:8s} {approach:9s}: no run found, skipped")
                results[(scenario, task, approach)] = None
                continue
            cell = protocol.Cell([next(pooled) for _ in entries[key]])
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
        if panels and opts.figure:
            written.add(plot.plot_trajectories(
                panels, env.config, out / f"trajectories-s{scenario}-{task}.png"))
    cells = [c for c in results.values() if c is not None]
    protocol.write_json([r for c in cells for r in c.results], out / "results.json", cells)
    tables = report.markdown_tables(results)
    wind = env_fields.get("wind", True)
    (out / "tables.md").write_text(
        f"Evaluation seed {opts.seed}, {opts.trials} trials per approach and setting, wind "
        f"{'on' if wind else 'off'}; `python eval.py --paper` at commit "
        f"{protocol.commit()}.\n\n" + tables)
    if opts.overwrite:  # the earlier sweep's trials and figures that this one did not replace
        for old in {*out.glob("trials/*.csv"), *out.glob("trajectories-*.png")} - written:
            old.unlink()
    print(tables)
    print(f"wrote {out / 'tables.md'}, {out / 'results.json'}, trials/ and figures in {out}")
    return results
