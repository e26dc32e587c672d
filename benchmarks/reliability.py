"""Reliability drills (BENCHMARKS.md, "Reliability"): `python benchmarks/reliability.py ...`

    kill  [--kills 10]   a short train.py run killed with SIGKILL at random moments (every
                         other kill while a checkpoint is being written) and resumed each
                         time; its logs and final checkpoint must equal an uninterrupted run's
    disk                 train.py with its run directory on a small tmpfs that fills up
                         during a checkpoint write (needs root to mount): the run must end
                         with one line and its previous checkpoint must stay usable
    soak  [--transitions 10000000 --num-envs 1024]
                         random actions in the batched env (scenario 2, wind on): counts
                         non-finite states and prints the resident memory as it goes

Each prints what it saw and ends with PASS or FAIL (exit code 0 or 1).
"""

from __future__ import annotations

import csv
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from uavjax import checkpoint, cli

ROOT = Path(__file__).resolve().parents[1]
# A short run of the real env (scenario 2, wind on) with a checkpoint at every chunk.
TINY = ["--total-steps", str(160 * 128), "--num-envs", "8", "--chunk-steps", "16",
        "--eval-every", "128", "--eval-episodes", "4", "--buffer-size", "4096",
        "--learning-starts", "256", "--batch-size", "32", "--mlp-hidden", "64",
        "--episode-length", "100", "--no-progress"]
VOLATILE = ("wall_s", "steps_per_s")  # columns that are wall-clock measurements


def _train(args: list[str], env: dict) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return [{k: v for k, v in r.items() if k not in VOLATILE} for r in csv.DictReader(f)]


def _items(run_dir: Path) -> dict:
    """The latest checkpoint's state and buffer leaves, read by orbax alone."""
    import numpy as np
    import orbax.checkpoint as ocp

    with ocp.CheckpointManager((run_dir / "checkpoints").absolute()) as mngr:
        step = mngr.latest_step()
        items = mngr.restore(step, args=ocp.args.Composite(
            state=ocp.args.StandardRestore(), buffer=ocp.args.StandardRestore()))
    return {"step": step} | {k: np.asarray(v) for item in ("state", "buffer")
                             for k, v in items[item].items()}


def _same_run(a: Path, b: Path) -> list[str]:
    """What differs between two finished runs (empty: the same)."""
    import numpy as np

    problems = [f"{name} differs" for name in ("progress.csv", "episodes.csv")
                if _rows(a / name) != _rows(b / name)]
    x, y = _items(a), _items(b)
    if x.keys() != y.keys():
        problems.append("the checkpoints hold other leaves")
    problems += [f"checkpoint leaf {k} differs" for k in x.keys() & y.keys()
                 if not np.array_equal(x[k], y[k])]
    return problems


def kill(kills: int, seed: int, work: Path) -> bool:
    rng = random.Random(seed)
    env = dict(os.environ, UAVJAX_JAX_CACHE=str(work / "jax_cache"))
    whole, killed = work / "whole", work / "killed"
    tic = time.time()
    proc = _train(["--run-dir", str(whole), *TINY], env)
    if proc.wait() != 0:
        print(f"the uninterrupted run failed: {proc.stderr.read().strip()}")
        return False
    span = time.time() - tic
    print(f"uninterrupted run: {span:.0f} s (compile included)")
    delivered, starts, failures = 0, 0, []
    while True:
        args = (["--resume", str(killed), "--no-progress"] if (killed / "checkpoints").is_dir()
                else ["--run-dir", str(killed), *TINY])
        old = _temporary(killed)  # what earlier kills left behind
        done = seen = _steps(killed)
        proc = _train(args, env)
        started, starts = time.time(), starts + 1
        during_write = delivered < kills and delivered % 2 == 1
        # A random moment of the training (not of the compile before it): after 1 to 8 new
        # checkpoints, plus up to one chunk's time.
        after, delay, deadline = rng.randint(1, 8), rng.uniform(0.0, 0.3), None
        while proc.poll() is None and delivered < kills:
            if during_write and _temporary(killed) - old:  # orbax is writing a new step
                break
            if not during_write:
                seen = seen | _steps(killed)  # two are kept: count every one written
                if deadline is None and len(seen - done) >= after:
                    deadline = time.time() + delay
                if deadline is not None and time.time() >= deadline:
                    break
            time.sleep(0.005)
        if delivered >= kills:  # every kill delivered: this start runs to the end
            proc.wait()
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            delivered += 1
            where = "during a checkpoint write" if during_write else "at a random moment"
            print(f"kill {delivered}: SIGKILL {where}, {time.time() - started:.1f} s after "
                  f"start {starts}; latest checkpoint {checkpoint.latest_step_or_none(killed)}",
                  flush=True)
            continue
        if proc.returncode != 0:
            failures.append(proc.stderr.read().strip().splitlines()[-1:])
            print(f"start {starts} failed: {failures[-1]}")
            if len(failures) > 2:
                return False
            continue
        break
    problems = _same_run(whole, killed)
    print(f"{delivered} kills, {starts} starts, {len(failures)} failed starts; "
          + ("resumed run == uninterrupted run (logs and every checkpoint leaf)" if not problems
             else "; ".join(problems[:5])))
    return not problems and not failures and delivered == kills


def _steps(run_dir: Path) -> set[str]:
    """The complete step folders of a run (checkpoints written so far)."""
    root = run_dir / "checkpoints"
    return {p.name for p in root.glob("*") if p.name.isdigit()} if root.is_dir() else set()


def _temporary(run_dir: Path) -> set[str]:
    """orbax's temporary step folders (a checkpoint being written)."""
    root = run_dir / "checkpoints"
    return {p.name for p in root.glob("*.orbax-checkpoint-tmp*")} if root.is_dir() else set()


def disk(work: Path, size_kb: int) -> bool:
    mount = work / "small_disk"
    mount.mkdir(parents=True, exist_ok=True)
    out = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs",
                          str(mount)], capture_output=True, text=True)
    if out.returncode != 0:
        print(f"cannot mount a tmpfs ({out.stderr.strip() or 'not root?'}): not measured")
        return False
    try:
        run_dir = mount / "run"
        env = dict(os.environ, UAVJAX_JAX_CACHE=str(work / "jax_cache"))
        proc = _train(["--run-dir", str(run_dir), *TINY], env)
        err = proc.communicate()[1].strip().splitlines()
        last = checkpoint.latest_step_or_none(run_dir)
        print(f"train.py on a {size_kb} kB tmpfs: exit code {proc.returncode}; stderr: "
              f"{err[-3:]}")
        copy = work / "after_full_disk"
        shutil.copytree(run_dir, copy)
    finally:
        subprocess.run(["umount", str(mount)], check=False)
    one_line = len([line for line in err if "error" in line]) == 1
    from uavjax.policy import load_policy

    load_policy(copy)  # the previous checkpoint is usable...
    resumed = _train(["--resume", str(copy), "--no-progress"], env).wait()  # ...and resumes
    print(f"last complete checkpoint {last}: load_policy reads it; --resume from it (on a "
          f"disk with room) exits {resumed}")
    return proc.returncode == 1 and one_line and isinstance(last, int) and resumed == 0


def soak(transitions: int, num_envs: int, steps_per_call: int) -> bool:
    import jax
    import jax.numpy as jnp
    import numpy as np

    import uavjax.envs as envs

    env = envs.wrap_for_training(envs.make(scenario=2, task="nav", wind=True))

    def record(s):
        finite = jnp.all(jnp.isfinite(s.pipeline_state.qpos), axis=-1)
        return jnp.sum(s.metrics["nonfinite"]), jnp.sum(~finite), jnp.sum(s.done)

    steps = envs.random_rollout(env, num_envs, steps_per_call, record)

    @jax.jit
    def rollout(state, key):
        state, (nonfinite, bad_qpos, done) = steps(state, key)
        return state, nonfinite.sum(), bad_qpos.sum(), done.sum()

    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), num_envs))
    calls = max(1, -(-transitions // (num_envs * steps_per_call)))  # at least `transitions`
    totals = np.zeros(3, np.int64)
    rss, tic = [], time.time()
    for i in range(calls):
        state, *counts = rollout(state, jax.random.PRNGKey(i + 1))
        totals += np.array([int(c) for c in counts])
        rss.append(_rss_mb())
        if i == 0:
            tic = time.time()  # after the compile
        if (i + 1) % max(1, calls // 10) == 0 or i + 1 == calls:
            done = (i + 1) * num_envs * steps_per_call
            rate = i * num_envs * steps_per_call / max(time.time() - tic, 1e-9)
            print(f"{done:>11,} transitions  {rate:8,.0f} /s  episodes {totals[2]:,}  "
                  f"non-finite {totals[0]}  rss {rss[-1]:.0f} MB", flush=True)
    growth = rss[-1] - rss[min(1, len(rss) - 1)]
    print(f"{calls * num_envs * steps_per_call:,} transitions at {num_envs} envs: "
          f"{totals[0]} non-finite states ({totals[1]} non-finite qpos), {totals[2]:,} "
          f"episodes; resident memory {rss[0]:.0f} MB after the first call, {rss[-1]:.0f} MB "
          f"at the end ({growth:+.0f} MB since the second call)")
    return totals[0] == 0 and totals[1] == 0 and growth < 50


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="benchmarks/reliability.py",
                        description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    k = sub.add_parser("kill", help="SIGKILL at random moments, resume, compare")
    k.add_argument("--kills", type=cli.positive_int, default=10)
    k.add_argument("--seed", type=cli.integer, default=0)
    d = sub.add_parser("disk", help="a full disk during a checkpoint write")
    d.add_argument("--size-kb", type=cli.positive_int, default=3000,
                   help="size of the tmpfs (default 3000 kB: a few checkpoints fit)")
    s = sub.add_parser("soak", help="random actions at length: finiteness and memory")
    s.add_argument("--transitions", type=cli.positive_int, default=10_000_000)
    s.add_argument("--num-envs", type=cli.positive_int, default=1024)
    s.add_argument("--steps-per-call", type=cli.positive_int, default=100)
    for p in (k, d):
        p.add_argument("--work", type=Path, default=None,
                       help="working folder (default: a new temporary one)")
    args = parser.parse_args(argv)
    if args.what == "soak":
        ok = soak(args.transitions, args.num_envs, args.steps_per_call)
    else:
        work = args.work or Path(tempfile.mkdtemp(prefix="uavjax-reliability-"))
        if any(work.iterdir()) if work.is_dir() else False:
            cli.fail(parser.prog, f"working folder {work} is not empty")
        work.mkdir(parents=True, exist_ok=True)
        ok = kill(args.kills, args.seed, work) if args.what == "kill" else \
            disk(work, args.size_kb)
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
