"""What `train.py` does once its arguments are parsed: one config per run, checked once,
then trained, with a stopped run saying how to continue (`train_command`).

A request names a new run (options on top of an approach's preset), `--resume` of a run,
a group of seeds, or the paper's sweep (one group per approach and scenario, each with its
budget of `PAPER_BUDGETS`). Every run is checked by `training.prepare` before the first one
compiles; bad input raises a one-line UsageError, which train.py turns into exit code 2.
"""

from __future__ import annotations

import dataclasses
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Any

from uavjax import checkpoint, configtree, paths, runlog, training
from uavjax.agents.config import PAPER_BUDGETS, TrainConfig, approach_config
from uavjax.errors import UsageError

# Options that --paper sets itself (and every env.* option: the paper's environment).
PAPER_SETS = ("algo", "net", "total_steps")
PAPER_ROOT = Path("runs") / "paper-train"


@dataclasses.dataclass
class TrainRequest:
    """A parsed train.py command line."""

    options: dict[str, Any]
    """The config fields given, by dotted name ("algo", "env.scenario", ...)."""
    approach: str | None = None
    preset: str | None = None
    """A named preset on top of the approach's (uavjax.agents.config.PRESETS)."""
    run_dir: Path | None = None
    resume: Path | None = None
    seeds: list[int] | None = None
    paper: bool = False
    devices: int | None = None
    progress: bool = True
    command: str = "python train.py"
    """The command line itself: a stopped sweep says to run it again."""


@dataclasses.dataclass
class Job:
    """One run or group to train: its checked `training.Run`, and where it goes."""

    run: training.Run
    where: Path
    """The run directory, or a group's folder."""
    group: bool


def new_config(options: dict[str, Any], approach: str | None = None,
               seed: int | None = None, preset: str | None = None) -> TrainConfig:
    """The config of a new run: the preset of `approach` (or of the options' algo and net),
    the named `preset` on top of it, then `options`; with init_from, the source run's algo,
    net and widths unless given (of `seed`'s run, where the source is a group)."""
    options = dict(options)
    if approach is not None and {"algo", "net"} & set(options):
        raise UsageError("--approach sets --algo and --net; give one or the other")
    if options.get("init_from"):
        first = seed if seed is not None else options.get("seed", TrainConfig.seed)
        source = training.learner_source_runs(options["init_from"], [first])[0]
        saved = checkpoint.learner_source_config(source)
        options = {name: getattr(saved, name) for name in checkpoint.NETWORK_FIELDS} | options
    try:
        return approach_config(approach, preset_name=preset, **configtree.nest(options))
    except TypeError as err:
        raise UsageError(str(err)) from None


def plan(request: TrainRequest) -> list[Job]:
    """The runs of a request, each checked (`training.prepare`); UsageError otherwise."""
    opts = request.options
    if request.seeds is not None and "seed" in opts:
        raise UsageError("--seed and --seeds: give one or the other")
    if request.paper:
        return _paper_plan(request)
    seeds = request.seeds
    if request.resume:
        if request.run_dir:
            raise UsageError("--resume RUN_DIR names the run; drop --run-dir")
        if seeds is not None:
            raise UsageError("--resume continues the run's own seeds; drop --seeds")
        if request.approach or request.preset:
            raise UsageError("--resume continues the run's approach; drop --approach and "
                             "--preset")
        where = request.resume
        if not where.is_dir():
            raise UsageError(f"run directory not found: {where}")
        group = training.group_seeds(where)
        seeds = group if group and checkpoint.latest_step(where) is None else None
        saved = checkpoint.read_config(training.seed_dir(where, seeds[0]) if seeds else where)
        config = configtree.replace(saved, opts)
    else:
        config = new_config(opts, request.approach, seeds[0] if seeds else None,
                            request.preset)
        where = request.run_dir or default_run_dir(config, seeds)
    return [_job(config, seeds, where, bool(request.resume), request.devices)]


def _job(config: TrainConfig, seeds: list[int] | None, where: Path, resume: bool,
         devices: int | None) -> Job:
    paths.check_writable_dir(where)
    if seeds:
        dirs = [training.seed_dir(where, s) for s in seeds]
    else:
        seeds, dirs = [config.seed], [where]
    return Job(training.prepare(config, seeds, dirs, resume, devices), where,
               group=dirs[0] != where)


def _paper_plan(request: TrainRequest) -> list[Job]:
    """A group per (approach, scenario) of PAPER_BUDGETS: its seeds that finished skipped,
    those stopped part-way resumed (with the options they were started with), the rest
    new."""
    if request.approach or request.resume:
        raise UsageError("--paper trains every approach: drop --approach / --resume")
    fixed = sorted(k for k in request.options if k in PAPER_SETS or k.startswith("env."))
    if fixed:
        raise UsageError(f"--paper sets {', '.join(fixed)} itself (the paper's environment, "
                         "PAPER_BUDGETS)")
    options = dict(request.options)
    seeds = request.seeds if request.seeds is not None else [options.pop("seed", 0)]
    root = request.run_dir or PAPER_ROOT
    paths.check_writable_dir(root)
    jobs = []
    for (approach, scenario), budget in PAPER_BUDGETS.items():
        config = new_config(options | {"total_steps": budget, "env.scenario": scenario},
                            approach, preset=request.preset)
        group_dir = root / f"{approach}-s{scenario}"
        todo: dict[str, list[int]] = {"done": [], "resume": [], "new": []}
        for s in seeds:
            run_dir = training.seed_dir(group_dir, s)
            step = checkpoint.latest_step(run_dir)
            finished = step is not None and (step >= budget or (
                training.ended(run_dir) and training.is_target_stop(runlog.stopped(run_dir))))
            todo["new" if step is None else "done" if finished else "resume"].append(s)
        print(f"train.py --paper: {approach} scenario {scenario}, {budget:,} steps: "
              + ", ".join(f"{k} {v}" for k, v in todo.items() if v))
        for key in ("resume", "new"):
            if todo[key]:
                dirs = [training.seed_dir(group_dir, s) for s in todo[key]]
                run = training.prepare(config, todo[key], dirs, key == "resume",
                                       request.devices)
                jobs.append(Job(run, group_dir, group=True))
    return jobs


def default_run_dir(config: TrainConfig, seeds: list[int] | None) -> Path:
    """runs/<algo>-<net>-s<scenario>-<task>-seed<S>-<date>-<time>."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    who = f"seeds{'-'.join(map(str, seeds))}" if seeds else f"seed{config.seed}"
    return Path(f"runs/{config.algo}-{config.net}-s{config.env.scenario}-{config.env.task}-"
                f"{who}-{stamp}")


# Running ----------------------------------------------------------------------------------
def _on_sigterm(signum, frame):
    training.STOP.set()  # the loop stops before its next chunk if the raise below is lost
    # (in a finaliser such as jax's gc callback; `execute` keeps Python from printing it)
    if not training.SAVING.is_set():  # else once every seed's checkpoint of the step is written
        raise training.Stopped


def train_command(request: TrainRequest, prog: str = "train.py") -> int:
    """Plan every run of the request, then train them in turn; the exit code: 0, 1 for a
    non-finite run or a failed checkpoint write, 130 / 143 when Ctrl-C / SIGTERM stopped
    it (with the command that continues). Bad input raises UsageError before anything
    trains."""
    jobs = plan(request)
    again = request.command if request.paper else None
    for job in jobs:
        code = execute(job, prog, request.progress, request.devices, again)
        if code:
            return code
    return 0


def execute(job: Job, prog: str, progress: bool, devices: int | None,
            again: str | None = None) -> int:
    """Train one planned job; its exit code (`train_command`). A stopped job says to run
    `again`, or else `python train.py --resume <its folder>`."""
    import absl.logging
    import jax

    from uavjax.agents.networks import bfloat16_warning

    absl.logging.set_verbosity(absl.logging.ERROR)  # orbax's warnings are not one-liners
    run, config = job.run, job.run.config
    env = config.env
    who = (f"seeds {','.join(map(str, run.seeds))}" if job.group
           else f"seed {config.seed}")
    split = devices or len(jax.devices())
    print(f"{prog}: {config.algo} ({config.net}), scenario {env.scenario}, {env.task}, "
          f"{'wind' if env.wind else 'no wind'}, {config.num_envs} envs, "
          f"{config.total_steps:,} steps, {who}"
          f"{f', split over {split} devices' if split > 1 else ''} -> {job.where}", flush=True)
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
        results = training.execute(run, progress=progress, devices=devices)
    except (training.NonFiniteError, checkpoint.CheckpointWriteError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, training.Stopped) as err:
        stopped = isinstance(err, training.Stopped)
        again = again or shlex.join(["python", "train.py", "--resume", str(job.where)])
        print(f"\n{prog}: {'terminated (SIGTERM)' if stopped else 'interrupted'}; continue "
              f"with: {again}", file=sys.stderr)
        return 143 if stopped else 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.unraisablehook = hook
        training.STOP.clear()
    for result, path in zip(results, run.run_dirs):
        why = result.get("stopped") or ""
        print(f"{prog}: done in {time.time() - start:.0f} s: step {int(result['step']):,}"
              f"{f' ({why})' if why else ''}, eval success {result['eval_success']:.2f}, "
              f"collision {result['eval_collision']:.2f}, time-out "
              f"{result['eval_timeout']:.2f}; policy: uavjax.load_policy('{path}')")
    return 0
