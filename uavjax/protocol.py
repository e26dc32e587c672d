"""The paper's evaluation protocol: paired batched trials, metrics, run discovery, tables.

Every approach of a setting flies the same trials: one key (from the seed) gives the same
targets and wind to all of them. The 100 trials are one jitted batched rollout
(`uavjax.evaluation.make_rollout`). `eval.py` is the command line over this module.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import math
import subprocess
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

import uavjax.envs as envs
from uavjax import checkpoint, evaluation
from uavjax.agents.config import APPROACHES, approach_of
from uavjax.baselines import bug2
from uavjax.policy import Policy

BUG2 = "3DBUG2"
ORDER = ("3DDC-S", "3DDC-D", "3DNDRL-S", "3DNDRL-D", BUG2)  # the paper's table order
SETTINGS = tuple((s, t) for t in envs.TASKS for s in envs.SCENARIOS)
# Trials come from fold_in(PRNGKey(seed), EVAL_TAG): a set apart from the 64 episodes that
# training evaluates on (tag 0x5EED), so the tables are on episodes no checkpoint saw.
EVAL_TAG = 0x7E57

# The paper's Table 1 (navigation): success %, time mean, time std (s).
PAPER_NAV = {
    (1, "3DDC-S"): (100, 56.48, 25.71), (1, "3DDC-D"): (100, 36.32, 18.67),
    (1, "3DNDRL-S"): (100, 27.03, 18.67), (1, "3DNDRL-D"): (100, 13.69, 0.85),
    (1, BUG2): (100, 21.92, 1.341),
    (2, "3DDC-S"): (69, 53.82, 25.10), (2, "3DDC-D"): (63, 19.56, 4.28),
    (2, "3DNDRL-S"): (19, 39.43, 22.21), (2, "3DNDRL-D"): (17, 49.27, 38.32),
    (2, BUG2): (32, 51.93, 26.83),
}
# Table 2 (waypoints): success %, time mean, time std (s; None where the paper has "-"),
# percentage of the waypoints reached.
PAPER_WAYPOINT = {
    (1, "3DDC-S"): (94, 155.82, 60.69, 95.34), (1, "3DDC-D"): (27, 200.44, 17.51, 71.42),
    (1, "3DNDRL-S"): (10, 135.22, 61.15, 47.08), (1, "3DNDRL-D"): (77, 76.99, 29.23, 86.44),
    (1, BUG2): (100, 145.94, 19.45, 100.0),
    (2, "3DDC-S"): (26, 145.16, 92.29, 37.95), (2, "3DDC-D"): (41, 85.88, 67.88, 51.632),
    (2, "3DNDRL-S"): (0, None, None, 3.46), (2, "3DNDRL-D"): (0, None, None, 2.24),
    (2, BUG2): (3, 90.95, 93.07, 11.42),
}


def trial_key(seed: int) -> jax.Array:
    return jax.random.fold_in(jax.random.PRNGKey(seed), EVAL_TAG)


@dataclasses.dataclass
class Result:
    """One approach on one setting."""

    approach: str
    scenario: int
    task: str
    wind: bool
    trials: int
    seed: int
    run_dir: str | None
    checkpoint_step: int | None
    metrics: dict[str, float]
    stats: evaluation.EpisodeStats  # numpy, per trial (path included)
    wall_s: float

    def summary(self) -> dict[str, Any]:
        """JSON-ready: everything but the per-trial stats, NaN as null, and the commit."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
               if f.name != "stats"}
        out["metrics"] = {k: None if isinstance(v, float) and not math.isfinite(v) else v
                          for k, v in self.metrics.items()}
        return out | {"commit": commit()}


def metrics(stats: evaluation.EpisodeStats, ctrl_dt: float, num_targets: int) -> dict:
    """`evaluation.summarise` plus the spreads and counts the paper's tables need.

    time_all: mean over all trials (the paper's figure: total time / trials), a collision
    counting its time until the crash and a time-out the whole limit; time_success: mean
    over the successful trials only. Both in seconds of simulated time, with their std.
    """
    m = evaluation.summarise(stats, ctrl_dt, num_targets)
    time = np.asarray(stats.steps) * ctrl_dt
    success = np.asarray(stats.success) > 0
    m["time_all_std"] = float(time.std())
    m["time_success_std"] = float(time[success].std()) if success.any() else float("nan")
    for key in ("success", "collision", "timeout"):
        m[f"n_{key}"] = int((np.asarray(getattr(stats, key)) > 0).sum())
    return m


def check_policy(policy: Policy, env, run_dir) -> None:
    """CheckpointError (one line) when the policy cannot fly this env."""
    if policy.obs_size != env.observation_size:
        raise checkpoint.CheckpointError(
            f"the checkpoint in {run_dir} takes observations of size {policy.obs_size}, the "
            f"evaluation env (scenario {env.config.scenario}, {env.config.task}) gives "
            f"{env.observation_size}")


def evaluate(env, trials: int, seed: int, policy: Policy | None = None,
             run_dir: str | Path | None = None) -> Result:
    """All `trials` of one approach (a trained `policy`, or BUG2 when None) in one jitted
    rollout; paths recorded for the figures."""
    if policy is None:
        params, approach, step = None, BUG2, None
    else:
        check_policy(policy, env, run_dir)
        params = policy.params
        approach, step = approach_of(policy.config), checkpoint.latest_step(run_dir)
    rollout = _rollout(env, trials, policy)
    tic = time.time()
    stats = jax.device_get(rollout(params, trial_key(seed)))
    cfg = env.config
    return Result(approach=approach, scenario=cfg.scenario, task=cfg.task, wind=cfg.wind,
                  trials=trials, seed=seed, run_dir=None if run_dir is None else str(run_dir),
                  checkpoint_step=step, metrics=metrics(stats, env.dt, env.num_targets),
                  stats=stats, wall_s=round(time.time() - tic, 1))


# Compiled rollouts, kept by what fixes them: an approach's trials on the same setting (other
# seeds, other checkpoints of one shape) compile once per process.
_ROLLOUTS: dict[tuple, Any] = {}


def _rollout(env, trials: int, policy: Policy | None):
    shape = None if policy is None else dataclasses.replace(
        policy.config, seed=0, total_steps=1, eval_every=1)  # what the actor's shape is not
    key = (env.config, trials, shape)
    if key not in _ROLLOUTS:
        if policy is None:
            fn, init = bug2.make_policy(env)
        else:
            fn, init = evaluation.on_obs(policy.apply), policy.initial_carry
        _ROLLOUTS[key] = jax.jit(evaluation.make_rollout(env, fn, init, trials, record=True))
    return _ROLLOUTS[key]


# Run discovery --------------------------------------------------------------------------
def find_runs(root: Path) -> dict[tuple[str, int], Path]:
    """(approach, scenario) -> run directory under `root`: runs with a checkpoint, trained
    in the paper's environment (every EnvConfig field at its default but the scenario); of
    several, the one trained longest (then the newest)."""
    found: dict[tuple[str, int], tuple[tuple, Path]] = {}
    for config_path in sorted(Path(root).glob("*/config.json")):
        run_dir = config_path.parent
        try:
            cfg = checkpoint.read_config(run_dir)
            step = checkpoint.latest_step(run_dir)
        except (checkpoint.CheckpointError, ValueError, OSError):
            continue
        if step is None or cfg.env != envs.EnvConfig(scenario=cfg.env.scenario):
            continue
        key = (approach_of(cfg), cfg.env.scenario)
        rank = (step, config_path.stat().st_mtime)
        if key[0] in APPROACHES and (key not in found or rank > found[key][0]):
            found[key] = (rank, run_dir)
    return {k: v for k, (_, v) in found.items()}


# Output ---------------------------------------------------------------------------------
@functools.cache
def commit() -> str | None:
    """The git commit of this checkout (once per process), or None outside git."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, cwd=Path(__file__).parent, timeout=10)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


TRIAL_FIELDS = ("trial", "success", "collision", "timeout", "time_s", "waypoints", "return",
                "target_distance", "target_x", "target_y", "target_z")


def write_trials(result: Result, path: Path, ctrl_dt: float) -> Path:
    """One CSV row per trial."""
    s = result.stats
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TRIAL_FIELDS)
        for i in range(result.trials):
            w.writerow([i, int(s.success[i] > 0), int(s.collision[i] > 0),
                        int(s.timeout[i] > 0), round(float(s.steps[i]) * ctrl_dt, 2),
                        int(s.waypoints[i]), float(s.ret[i]), round(float(s.distance[i]), 3),
                        *(round(float(v), 3) for v in s.target[i])])
    return path


def write_json(results: list[Result], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([r.summary() for r in results], indent=1, allow_nan=False))
    return path


def _pm(mean, std, digits=2) -> str:
    if mean is None or not math.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _verdict(ours: float, paper: float) -> str:
    return "beats" if ours > paper else ("ties" if ours == paper else "misses")


def format_result(r: Result) -> str:
    """A plain-text table of one evaluation."""
    m = r.metrics
    rows = [
        ("approach", r.approach + (f" ({r.run_dir}, step {r.checkpoint_step})" if r.run_dir
                                   else "")),
        ("setting", f"scenario {r.scenario}, {r.task}, wind {'on' if r.wind else 'off'}, "
                    f"{r.trials} trials, seed {r.seed}"),
        ("success", f"{100 * m['success']:.0f} % ({m['n_success']}/{r.trials})"),
        ("collisions", f"{m['n_collision']}"),
        ("time-outs", f"{m['n_timeout']}"),
        ("time, all trials (s)", _pm(m["time_all"], m["time_all_std"])),
        ("time, successes (s)", _pm(m["time_success"], m["time_success_std"])),
        ("waypoints reached", f"{m['waypoint_pct']:.1f} %"),
        ("mean target distance (m)", f"{m['target_distance']:.2f}"),
        ("wall clock (s, any compile included)", f"{r.wall_s}"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def markdown_tables(results: dict[tuple[int, str, str], Result | None]) -> str:
    """The paper's Table 1 (navigation) and Table 2 (waypoints), ours beside theirs.

    `results[(scenario, task, approach)]` is None for an approach without a trained run.
    """
    out = []
    titles = (("nav", "Table 1: navigation task"), ("waypoint", "Table 2: waypoint task"))
    for task, title in titles:
        if not any(k[1] == task for k in results):
            continue
        wp = task == "waypoint"
        head = ["Scenario", "Approach", "Success", "paper", "vs paper",
                "Time, all trials (s)", "paper", "Time, successes (s)"]
        head += ["Waypoints %", "paper"] if wp else []
        head += ["Coll.", "Time-outs", "Run (checkpoint step)"]
        lines = [f"**{title}** (ours beside the paper's; times are simulated seconds, "
                 "mean ± std)", "", "| " + " | ".join(head) + " |",
                 "|" + "---|" * len(head)]
        for scenario in envs.SCENARIOS:
            for approach in ORDER:
                key = (scenario, task, approach)
                if key not in results:
                    continue
                r = results[key]
                paper = (PAPER_WAYPOINT if wp else PAPER_NAV)[(scenario, approach)]
                row = [str(scenario), approach]
                if r is None:
                    row += ["not trained", f"{paper[0]} %", "", "", _pm(paper[1], paper[2]), ""]
                    row += ["", f"{paper[3]} %"] if wp else []
                    row += ["", "", ""]
                else:
                    m = r.metrics
                    ours = 100 * m["success"]
                    verdict = _verdict(round(ours), paper[0])
                    if wp:
                        verdict += f" / {_verdict(round(m['waypoint_pct'], 1), paper[3])}"
                    row += [f"{ours:.0f} %", f"{paper[0]} %", verdict,
                            _pm(m["time_all"], m["time_all_std"]), _pm(paper[1], paper[2]),
                            _pm(m["time_success"], m["time_success_std"])]
                    row += [f"{m['waypoint_pct']:.1f} %", f"{paper[3]} %"] if wp else []
                    run = ("-" if r.run_dir is None
                           else f"`{Path(r.run_dir).name}` ({r.checkpoint_step})")
                    row += [str(m["n_collision"]), str(m["n_timeout"]), run]
                lines.append("| " + " | ".join(row) + " |")
        if wp:
            lines += ["", "vs paper: success / waypoint percentage."]
        out.append("\n".join(lines))
    return "\n\n".join(out) + "\n"
