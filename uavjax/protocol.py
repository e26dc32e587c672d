"""The paper's evaluation protocol: paired batched trials, metrics, intervals over seeds,
run discovery and the result files (the tables they make: uavjax.report).

Every approach of a setting flies the same trials: one key (from the seed) gives the same
targets and wind to all of them. The 100 trials fly side by side, batched: on a CPU stepped
from Python with the env's compiled programs shared by every policy of the setting, and by
every setting that differs only in the values of its sensor faults and vehicle ranges
(`uavjax.evaluation.Flight`), several policies at once in threads, on an accelerator the
seeds of an approach stacked in one jitted rollout (`uavjax.evaluation.make_rollout`).
`eval.py` (uavjax.eval_modes) is the command line over this module.
"""

from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import functools
import json
import math
import os
import subprocess
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

import uavjax.envs as envs
from uavjax import checkpoint, evaluation, sharding
from uavjax.agents.config import APPROACHES, approach_of
from uavjax.baselines import bug2
from uavjax.envs import variation, worlds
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
    ctrl_dt: float
    num_targets: int
    train_seed: int | None = None
    """The training seed of the run (None for BUG2)."""

    def per_trial(self, name: str) -> np.ndarray:
        """One value per trial: success (0/1), time_all (s), waypoint_pct (%)."""
        s = self.stats
        return {"success": lambda: (np.asarray(s.success) > 0).astype(float),
                "time_all": lambda: np.asarray(s.steps, float) * self.ctrl_dt,
                "waypoint_pct": lambda: 100.0 * np.asarray(s.waypoints, float)
                / self.num_targets}[name]()

    @property
    def label(self) -> str:
        """The approach, and the run's folder name for a trained one (figure legends)."""
        return self.approach + ("" if self.run_dir is None else f" {Path(self.run_dir).name}")

    def summary(self) -> dict[str, Any]:
        """JSON-ready: everything but the per-trial stats, NaN as null, and the commit."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
               if f.name not in ("stats", "ctrl_dt", "num_targets")}
        out["metrics"] = finite(self.metrics)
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
    if stats.layout is not None:  # random worlds: success by obstacle count
        n = np.asarray(worlds.count(stats.layout))
        m["success_by_obstacles"] = {int(k): float(success[n == k].mean())
                                     for k in np.unique(n)}
        m["trials_by_obstacles"] = {int(k): int((n == k).sum()) for k in np.unique(n)}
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
    return evaluate_all(env, trials, seed, [(policy, run_dir)])[0]


def evaluate_all(env, trials: int, seed: int,
                 entries: list[tuple[Policy | None, str | Path | None]],
                 stack: bool | None = None) -> list[Result]:
    """`evaluate` of each (policy, run_dir) of `entries` (None: BUG2), in their order, on
    the same trials, the policies of one kind (Policy.signature: the seeds or checkpoints
    of one approach) with one compiled program. With `stack` (default: on an accelerator,
    where a batch of more episodes costs little more) they fly in one call, their params
    stacked and the rollout vmapped over them; otherwise each on its own, stepped from
    Python with the env's programs shared by every policy of the setting (evaluation.Flight),
    as many at once as the CPU has cores (one flight's small steps leave cores idle).
    Either way each policy's trials are those it flies alone."""
    for policy, run_dir in entries:
        if policy is not None:
            check_policy(policy, env, run_dir)
    calls = _calls(env, trials, seed, entries, stack)
    programs, waits = [], []
    for key, members, args in calls:  # compiled (or awaited) here, flown below
        tic = time.time()
        policy = entries[members[0]][0]
        programs.append(_compiled(key, env, policy, args) if key[3] is not None
                        else _stepped_rollout(env, trials, policy))
        waits.append(time.time() - tic)

    def fly(i: int):
        tic = time.time()
        stats = jax.device_get(programs[i](*calls[i][2]))
        return stats, waits[i] + time.time() - tic

    flights = all(key[3] is None for key, _, _ in calls)
    workers = min(len(calls), os.cpu_count() or 1) if flights else 1
    # BUG2's flight (its planner the slowest policy) first, so that it does not end alone
    order = sorted(range(len(calls)), key=lambda i: calls[i][0][2] is not None)
    with concurrent.futures.ThreadPoolExecutor(max(workers, 1), "uavjax-fly") as pool:
        futures = {i: pool.submit(fly, i) for i in order}
        flown = [futures[i].result() for i in range(len(calls))]
    results: dict[int, Result] = {}
    for (key, members, _), (stats, wall) in zip(calls, flown):
        for k, i in enumerate(members):
            s = stats if key[3] is None else jax.tree.map(lambda x, k=k: x[k], stats)
            results[i] = _result(env, trials, seed, *entries[i], s,
                                 round(wall / len(members), 1))
    return [results[i] for i in range(len(entries))]


def compile_ahead(jobs: list[tuple[Any, int, list[tuple[Policy | None, Any]]]],
                  stack: bool | None = None) -> None:
    """Start compiling, one after another in a background thread, the programs that
    `evaluate_all(env, trials, seed, entries)` of each (env, trials, entries) of `jobs`
    will run, so that each compiles while the evaluations before it fly (XLA compiles
    with Python's lock released). `evaluate_all` waits for a program still compiling."""
    global _POOL
    _POOL = _POOL or concurrent.futures.ThreadPoolExecutor(1, "uavjax-compile")
    for env, trials, entries in jobs:
        policies = {}  # a flight's policies to compile: one per actor key
        for key, members, args in _calls(env, trials, 0, entries, stack):
            policy = entries[members[0]][0]
            if key[3] is None:
                policies[_actor_key(env, trials, policy)] = policy
            elif key not in _ROLLOUTS and key not in _AHEAD:
                _AHEAD[key] = _POOL.submit(lambda *a: {a[0]: _compile(*a[1:])}, key, env,
                                           trials, policy, key[3], args)
        todo = {k: p for k, p in policies.items() if k not in _ROLLOUTS and k not in _AHEAD}
        flight = _flight_key(env, trials)
        if todo or (policies and flight not in _ROLLOUTS and flight not in _AHEAD):
            future = _POOL.submit(_prepare, env, trials, list(todo.values()))
            for k in [flight, *todo]:
                _AHEAD.setdefault(k, future)


def _prepare(env, trials: int, policies: list[Policy | None]) -> dict[tuple, Any]:
    """A setting's flight (compiled, or the one compiled before) and each of `policies`
    compiled on its first state (the arguments, shardings included, of its calls)."""
    key = _flight_key(env, trials)
    flight = _ROLLOUTS[key] if key in _ROLLOUTS else _flight(env, trials)
    state = flight.warm(trial_key(0))
    parts = {key: flight}
    for policy in policies:
        fn, init = _actor(env, trials, policy)
        jax.block_until_ready(fn(params_of(env, policy), state, init((trials,))))
        parts[_actor_key(env, trials, policy)] = fn, init
    return parts


def _calls(env, trials: int, seed: int, entries, stack: bool | None
           ) -> list[tuple[tuple, list[int], tuple]]:
    """(program key, indices into `entries`, arguments) of each call that flies `entries`
    (evaluate_all): BUG2 once (its trials are the same for every entry of it); each kind of
    policy once with its members' params stacked, or (without `stack`) each policy."""
    if stack is None:
        stack = jax.default_backend() != "cpu"
    kinds: dict[Any, list[int]] = {}
    for i, (policy, _) in enumerate(entries):
        kinds.setdefault(None if policy is None else policy.signature, []).append(i)
    calls = []
    for signature, members in kinds.items():
        if signature is None:
            calls.append(((env.config, trials, None, None), members,
                          (params_of(env, None), trial_key(seed))))
        elif stack:
            params = jax.tree.map(lambda *x: np.stack(x), *[entries[i][0].params
                                                             for i in members])
            calls.append(((env.config, trials, signature, len(members)), members,
                          (params, trial_key(seed))))
        else:
            calls += [((env.config, trials, signature, None), [i],
                       (entries[i][0].params, trial_key(seed))) for i in members]
    return calls


def _result(env, trials: int, seed: int, policy: Policy | None, run_dir, stats,
            wall_s: float) -> Result:
    """The Result of one entry of evaluate_all from its trials' stats."""
def _result(env, trials: int, seed: int, policy: Policy | None, run_dir, stats,
            wall_s: float) -> Result:
    if policy is None:
        approach, step, train_seed = BUG2, None, None
    else:
        approach, train_seed = approach_of(policy.config), policy.config.seed
        step = checkpoint.latest_step(run_dir) if policy.step is None else policy.step
    cfg = env.config
    return Result(approach=approach, scenario=cfg.scenario, task=cfg.task, wind=cfg.wind,
                  trials=trials, seed=seed, run_dir=None if run_dir is None else str(run_dir),
                  checkpoint_step=step, metrics=metrics(stats, env.dt, env.num_targets),
                  stats=stats, wall_s=wall_s, ctrl_dt=env.dt, num_targets=env.num_targets,
                  train_seed=train_seed)


# Statistics over training seeds ------------------------------------------------------
LEVEL = 0.95
RESAMPLES = 10_000


def bootstrap_interval(per_seed: list[np.ndarray], level: float = LEVEL,
                       resamples: int = RESAMPLES, seed: int = 0) -> tuple[float, float, float]:
    """(mean, low, high): the mean over seeds of each seed's mean over its trials, and its
    `level` percentile interval from a two-stage bootstrap: seeds resampled with
    replacement, and each seed's trials resampled with replacement (so that one seed still
    gets the trials' sampling noise). Fixed `seed`: the same data give the same interval.

    With few seeds a percentile bootstrap is too narrow (with 3 seeds it can only see 10
    distinct seed draws); the tables give the number of seeds beside every interval."""
    rng = np.random.default_rng(seed)
    values = [np.asarray(v, float) for v in per_seed]
    trial_means = np.stack([v[rng.integers(0, len(v), (resamples, len(v)))].mean(axis=1)
                            for v in values])  # (seeds, resamples)
    pick = rng.integers(0, len(values), (resamples, len(values)))
    boot = trial_means[pick, np.arange(resamples)[:, None]].mean(axis=1)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(boot, [tail, 100 - tail])
    return float(np.mean([v.mean() for v in values])), float(low), float(high)


@dataclasses.dataclass
class Cell:
    """One approach on one setting over its training seeds (one Result per seed; BUG2 has
    one, trained on nothing)."""

    results: list[Result]

    @property
    def first(self) -> Result:
        return self.results[0]

    def interval(self, name: str) -> tuple[float, float, float]:
        """(mean, low, high) of a per-trial metric (Result.per_trial) over the seeds."""
        return bootstrap_interval([r.per_trial(name) for r in self.results])

    def summary(self) -> dict[str, Any]:
        """The cell's figures over seeds: each per-trial metric's mean and interval, the
        pooled time of the successes, collisions and time-outs per seed."""
        out: dict[str, Any] = {"approach": self.first.approach, "scenario": self.first.scenario,
                               "task": self.first.task, "seeds": len(self.results),
                               "train_seeds": [r.train_seed for r in self.results],
                               "level": LEVEL}
        for name in ("success", "time_all", "waypoint_pct"):
            out[name], out[f"{name}_low"], out[f"{name}_high"] = self.interval(name)
        times = np.concatenate([r.per_trial("time_all")[r.per_trial("success") > 0]
                                for r in self.results])
        out["time_success"] = float(times.mean()) if times.size else None
        out["time_success_std"] = float(times.std()) if times.size else None
        for key in ("n_collision", "n_timeout"):
            out[key] = float(np.mean([r.metrics[key] for r in self.results]))
        return out


# Compiled programs, kept by what fixes them: stacked rollouts by the setting, the trial
# count, what the policy computes (Policy.signature) and how many fly at once; flights'
# env programs by the setting's structure (its faults' and vehicle ranges' values are
# inputs: uavjax.envs.variation) and the trial count, their policies by the signature
# (BUG2's by the setting): other seeds, checkpoints, runs and approaches share them.
# _AHEAD: those being compiled in compile_ahead's thread.
_ROLLOUTS: dict[tuple, Any] = {}
_AHEAD: dict[tuple, concurrent.futures.Future] = {}
_POOL: concurrent.futures.ThreadPoolExecutor | None = None


def rollout_policy(env, policy: Policy | None):
    """(rollout policy, initial carry) of a trained `policy`, or of BUG2 when None, in the
    interface of `evaluation.make_rollout` (also what uavjax.video flies); its params are
    `params_of(env, policy)`."""
    if policy is None:
        return bug2.make_policy(env)
    return evaluation.on_obs(policy.apply), policy.initial_carry


def params_of(env, policy: Policy | None):
    """What `rollout_policy(env, policy)` flies `env` with: a trained policy's params, or
    BUG2's: the env's fault magnitudes (uavjax.envs.variation.values), so that one compiled
    BUG2 flies every env of one structure."""
    return variation.values(env.config) if policy is None else policy.params


def _compile(env, trials: int, policy: Policy | None, stacked: int | None, args):
    """The compiled rollout of `trials` (BUG2 when `policy` is None); with `stacked`, of
    that many policies of `policy`'s kind at once (params with a leading axis, vmapped)."""
    fn, init = rollout_policy(env, policy)
    rollout = evaluation.make_rollout(  # trials split over the devices
        env, fn, init, trials, record=True,
        constrain=sharding.episode_constraint(sharding.make_mesh(), trials))
    if stacked is not None:
        rollout = jax.vmap(rollout, in_axes=(0, None))
    return jax.jit(rollout).lower(*args).compile()


def _compiled(key: tuple, env, policy: Policy | None, args):
    """The program of `key` (see _calls): compiled before, being compiled ahead
    (compile_ahead), or compiled now."""
    return _cached(key, lambda: _compile(env, key[1], policy, key[3], args))


def _cached(key: tuple, make):
    """What `make()` made for `key`: before, in compile_ahead's thread (whose job may have
    made more than it), or now."""
    if key not in _ROLLOUTS:
        ahead = _AHEAD.pop(key, None)
        if ahead is not None:
            _ROLLOUTS.update(ahead.result())
        if key not in _ROLLOUTS:
            _ROLLOUTS[key] = make()
    return _ROLLOUTS[key]


def _flight_key(env, trials: int) -> tuple:
    # an env's faults' and ranges' values are its flight's inputs (uavjax.envs.variation)
    return ("flight", type(env).__name__, variation.structure(env.config), trials)


def _actor_key(env, trials: int, policy: Policy | None) -> tuple:
    # a trained policy reads the observation alone; BUG2 reads the env's state (its fault
    # magnitudes its params: params_of)
    return (("actor", policy.signature, trials) if policy is not None
            else ("bug2", type(env).__name__, variation.structure(env.config), trials))


def _flight(env, trials: int) -> evaluation.Flight:
    """The env's programs for `trials` episodes (trials split over the devices), compiled
    at their first call."""
    return evaluation.Flight(env, trials, record=True, constrain=sharding.episode_constraint(
        sharding.make_mesh(), trials))


def _actor(env, trials: int, policy: Policy | None):
    """(jitted rollout policy, initial carry) of `policy` (BUG2 when None), compiled at its
    first call: a trained policy's `apply` serves every policy of its signature."""
    fn, init = rollout_policy(env, policy)
    return (jax.jit(fn) if policy is None else fn), init  # on_obs(jitted apply)


def stepped(env, trials: int, policy: Policy | None):
    """(flight, jitted rollout policy, initial carry) with which `evaluate` flies `policy`'s
    `trials` (BUG2 when None) stepped from Python (evaluation.Flight.fly), as on a CPU: the
    programs compiled before, being compiled ahead, or made now (uavjax.video films with
    them)."""
    flight = _cached(_flight_key(env, trials), lambda: _flight(env, trials))
    return (flight, *_cached(_actor_key(env, trials, policy),
                             lambda: _actor(env, trials, policy)))


def _stepped_rollout(env, trials: int, policy: Policy | None):
    """`rollout(params, key) -> EpisodeStats` of `policy`'s trials (`stepped`)."""
    flight, fn, init = stepped(env, trials, policy)
    return functools.partial(flight.fly, fn, init, values=variation.values(env.config))


# Choosing a checkpoint on a validation set (eval.py --choose) -------------------------
# The settings a checkpoint is judged on, in the order of the rule.
CHOICE_SETTINGS = {"mission": {"scenario": 2, "task": "waypoint"},
                   "nav": {"scenario": 2, "task": "nav"},
                   "held-out": {"scenario": "random", "held_out_worlds": True}}
CHOICE_RULE = ("Rule: the highest success on the scenario-2 waypoint mission; ties broken by "
               "scenario-2 navigation, then by held-out random worlds, then by the later step.")


def choose_step(successes: dict[int, tuple[float, ...]]) -> int:
    """The step of the highest successes (in CHOICE_SETTINGS' order), the later on a tie."""
    return max(successes, key=lambda step: (*successes[step], step))


# Run discovery --------------------------------------------------------------------------
def find_runs(root: Path) -> dict[tuple[str, int], list[Path]]:
    """(approach, scenario) -> run directories under `root` (searched to any depth, so the
    seed<S>/ runs of a group count), one per training seed: runs with a checkpoint, trained
    in the paper's environment (every EnvConfig field at its default but the scenario); of
    several runs of one seed, the one trained longest (then the newest). Sorted by seed."""
    found: dict[tuple[str, int, int], tuple[tuple, Path]] = {}
    for config_path in sorted(Path(root).rglob("config.json")):
        run_dir = config_path.parent
        try:
            cfg = checkpoint.read_config(run_dir)
            step = checkpoint.latest_step(run_dir)
        except (checkpoint.CheckpointError, ValueError, OSError):
            continue
        if step is None or cfg.env != envs.EnvConfig(scenario=cfg.env.scenario):
            continue
        key = (approach_of(cfg), cfg.env.scenario, cfg.seed)
        rank = (step, config_path.stat().st_mtime)
        if key[0] in APPROACHES and (key not in found or rank > found[key][0]):
            found[key] = (rank, run_dir)
    runs: dict[tuple[str, int], list[Path]] = {}
    for (approach, scenario, _), (_, run_dir) in sorted(found.items()):
        runs.setdefault((approach, scenario), []).append(run_dir)
    return runs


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
        w.writerow(TRIAL_FIELDS + (() if s.layout is None else ("world", "obstacles")))
        for i in range(result.trials):
            w.writerow([i, int(s.success[i] > 0), int(s.collision[i] > 0),
                        int(s.timeout[i] > 0), round(float(s.steps[i]) * ctrl_dt, 2),
                        int(s.waypoints[i]), float(s.ret[i]), round(float(s.distance[i]), 3),
                        *(round(float(v), 3) for v in s.target[i]),
                        *([] if s.layout is None else [int(s.layout.world[i]),
                                                      int(worlds.count(s.layout)[i])])])
    return path


def write_json(results: list[Result], path: Path, cells: list[Cell] | None = None) -> Path:
    """The per-run summaries (a list); with `cells`, {"cells": the figures over seeds,
    "runs": the per-run summaries}."""
    path.parent.mkdir(parents=True, exist_ok=True)
    runs = [r.summary() for r in results]
    data = runs if cells is None else {"cells": [finite(c.summary()) for c in cells],
                                       "runs": runs}
    path.write_text(json.dumps(data, indent=1, allow_nan=False))
    return path


def finite(d: dict) -> dict:
    """JSON-ready: NaN and infinities as None."""
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in d.items()}
