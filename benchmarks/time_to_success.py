"""Time to a success rate: how long a train.py command takes, from its start, until its
periodic evaluation first reaches a success (default 0.9), per seed.

    python benchmarks/time_to_success.py -- --algo td3                 # the default command
    python benchmarks/time_to_success.py --seeds 0,1,2 -- --algo sac   # a group of seeds
    python benchmarks/time_to_success.py --brax                        # brax's SAC, the yardstick

Runs the command (train.py, or benchmarks/brax_sac.py with --brax) in a subprocess into a
fresh run folder, watches each seed's progress.csv as it grows (the wall clock of every row
from the command's start: imports and compiles included) and stops the command once every
seed has reached the success or `--budget` seconds have passed. Prints, per seed, the
transitions and the wall clock of its first evaluation at or above the success, then the
median over the seeds and, for a group, the median divided by the number of seeds (the per
seed share of one process).
"""

from __future__ import annotations

import argparse
import csv
import shlex
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def crossing(path: Path, success: float) -> int | None:
    """The step of progress.csv's first row whose eval_success >= `success`, or None."""
    if not path.exists():
        return None
    with path.open() as f:
        for row in csv.DictReader(f):
            value = row.get("eval_success") or "nan"
            if float(value) >= success:
                return int(float(row["step"]))
    return None


def watch(command: list[str], progress: dict[int, Path], success: float, budget: float,
          poll: float = 1.0, to_end: bool = False) -> dict[int, tuple[int, float] | None]:
    """Run `command`; {seed: (step, seconds from the start) of its first evaluation at
    `success`, or None}. The time of a row is when it appeared in the file (within
    `poll` s). The command is stopped once every seed has crossed (with `to_end`: left to
    end on its own) or after `budget` s."""
    start = time.time()
    proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    found: dict[int, tuple[int, float] | None] = dict.fromkeys(progress)
    try:
        while proc.poll() is None and time.time() - start < budget:
            time.sleep(poll)
            for seed, path in progress.items():
                if found[seed] is None:
                    step = crossing(path, success)
                    if step is not None:
                        found[seed] = (step, time.time() - start)
                        print(f"seed {seed}: {success:.2f} at {step:,} transitions, "
                              f"{found[seed][1]:.0f} s", flush=True)
            if not to_end and all(v is not None for v in found.values()):
                break
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=120)
            except subprocess.TimeoutExpired:
                proc.kill()
    if proc.returncode not in (0, 143, -signal.SIGTERM) and not any(found.values()):
        err = proc.stderr.read() if proc.stderr else ""
        raise SystemExit(f"time_to_success: the command failed ({proc.returncode}): "
                         f"{err.strip().splitlines()[-1:] or ''}")
    for seed, path in progress.items():  # a row written as the command ended
        if found[seed] is None and crossing(path, success) is not None:
            found[seed] = (crossing(path, success), time.time() - start)
    return found


def main(argv: list[str] | None = None) -> int:
    from uavjax import cli

    parser = cli.Parser(prog="benchmarks/time_to_success.py",
                        description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=cli.seed_list, default=None, metavar="S,S,...",
                        help="train.py --seeds (default: one seed, train.py's --seed)")
    parser.add_argument("--success", type=float, default=0.9, help="default 0.9")
    parser.add_argument("--budget", type=float, default=3600.0,
                        help="seconds after which the command is stopped (default 3600)")
    parser.add_argument("--brax", action="store_true",
                        help="time benchmarks/brax_sac.py instead of train.py")
    parser.add_argument("--to-end", action="store_true",
                        help="let the command end on its own (its stop rule, its total "
                             "steps) within the budget instead of stopping it once every "
                             "seed has crossed")
    parser.add_argument("--run-dir", type=Path, default=None,
                        help="where the run goes (default a fresh temporary folder)")
    parser.add_argument("options", nargs=argparse.REMAINDER,
                        help="after --: the command's own options")
    args = parser.parse_args(argv)
    options = args.options[1:] if args.options[:1] == ["--"] else args.options
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="uavjax-tts-")) / "run"
    if args.brax:
        if args.seeds:
            cli.fail(parser.prog, "--brax times one seed (give its --seed among the options)")
        command = [sys.executable, str(ROOT / "benchmarks" / "brax_sac.py"), *options,
                   "--run-dir", str(run_dir)]
        progress = {0: run_dir / "progress.csv"}
    else:
        seeds = args.seeds or [None]
        command = [sys.executable, str(ROOT / "train.py"), *options, "--run-dir",
                   str(run_dir), "--no-progress"]
        if args.seeds:
            command += ["--seeds", ",".join(map(str, args.seeds))]
        progress = {s: (run_dir / f"seed{s}" if s is not None else run_dir) / "progress.csv"
                    for s in seeds}
    print(f"time_to_success: {shlex.join(command)}", flush=True)
    found = watch(command, progress, args.success, args.budget, to_end=args.to_end)
    reached = [v for v in found.values() if v is not None]
    for seed, value in found.items():
        if value is None:
            print(f"seed {seed}: not at {args.success:.2f} within the budget")
    if len(reached) * 2 > len(found):  # the median seed crossed
        steps = statistics.median_low(sorted(v[0] for v in reached)
                                      + [10 ** 12] * (len(found) - len(reached)))
        wall = statistics.median_low(sorted(v[1] for v in reached)
                                     + [1e12] * (len(found) - len(reached)))
        share = f", {wall / len(found):.0f} s per seed" if len(found) > 1 else ""
        print(f"median: {steps:,} transitions, {wall:.0f} s{share} (run in {run_dir})")
    else:
        print(f"median: not at {args.success:.2f} within the budget (run in {run_dir})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
