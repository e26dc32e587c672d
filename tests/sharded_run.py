"""Run by tests/test_sharding.py in a subprocess with two forced CPU devices
(XLA_FLAGS=--xla_force_host_platform_device_count=2): the same training chunks and
evaluation on one device and split over two, and how far apart they end; the real env's
initial state, likewise. Prints JSON."""

import dataclasses
import json
import os
import sys

import jax
import numpy as np

from stub_env import TINY, StubEnv
from uavjax import sharding, training


def max_diff(a, b) -> float:
    return max(float(np.max(np.abs(np.asarray(x, np.float64) - np.asarray(y, np.float64))))
               if np.size(x) else 0.0 for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def joined(parts):
    """Per-seed states or evaluations (each with a seed axis of one) as one of all seeds."""
    return training.stack_states([training.seed_state(x, 0) for x in parts])


def compare(seeds, env, cfg, chunks, evaluate=True):
    """`seeds` trained for `chunks` chunks (0: their initial states alone) on two devices
    against each seed alone on one (a group's seed k is its one-seed run:
    tests/test_seeds.py), so that every reference is the one program that the parent
    process and "port" compile too."""
    # train()'s own trainers: train_and_resume compiles nothing again
    one = training.shared_trainer(cfg, env, devices=1)
    two = training.shared_trainer(cfg, env, devices=2)
    a, b = [one.init([s]) for s in seeds], two.init(seeds)
    report = {"init": max_diff(joined(a), b), "split_axis": sharding.split_axis(
        two.mesh, len(seeds), cfg.num_envs)}
    shards = {len(x.sharding.device_set) for x in jax.tree.leaves(b.env_state) if x.size}
    report["env_state_devices"] = sorted(shards)
    report["obs_shard_shape"] = list(b.env_state.obs.addressable_shards[0].data.shape)
    if not chunks:  # the initial states alone
        return report
    for _ in range(chunks):
        a, out_a = zip(*[one.chunk(x) for x in a])
        b, out_b = two.chunk(b)
    params = joined([x.params for x in a])
    report["params"] = max_diff(params, b.params)
    report["params_scale"] = max(float(np.max(np.abs(x))) for x in jax.tree.leaves(params))
    report["obs"] = max_diff(joined([x.env_state.obs for x in a]), b.env_state.obs)
    done = np.concatenate([o["done"] for o in out_a], axis=1)  # (steps, seeds, envs)
    report["done_equal"] = bool(np.array_equal(done, out_b["done"]))
    report["learned"] = float(out_a[0]["learned"])
    report["sharded_after"] = len(b.env_state.obs.sharding.device_set)
    if not evaluate:
        return report
    ev_a = joined([one.evaluate(x.params.actor, one.eval_keys([s])) for x, s in zip(a, seeds)])
    ev_b = two.evaluate(b.params.actor, two.eval_keys(seeds))
    report["eval_return"] = max_diff(ev_a.ret, ev_b.ret)
    report["eval_success_equal"] = bool(np.array_equal(ev_a.success, ev_b.success))
    return report


def rows(run_dir) -> list[dict]:
    """progress.csv's step and evaluation columns (what float32 rounding leaves equal)."""
    import csv

    with open(run_dir / "progress.csv") as f:
        return [{k: r[k] for k in ("step", "eval_success", "eval_collision", "eval_timeout")}
                for r in csv.DictReader(f)]


def save_device_arrays(run_dir, state, cfg) -> list[int]:
    """Checkpoint 0 of one seed's `state` as uavjax wrote checkpoints before 2026-12-25: the
    device arrays themselves, here split over two devices (checkpoint.save now writes host
    copies); the device counts of its env-state leaves."""
    import orbax.checkpoint as ocp

    from uavjax import checkpoint

    rest, buffer = checkpoint._split(state)
    with checkpoint._manager(run_dir, True) as mngr:
        mngr.save(0, args=ocp.args.Composite(
            state=ocp.args.StandardSave(rest), policy=ocp.args.StandardSave(state.params.actor),
            config=ocp.args.JsonSave(cfg.to_json()),
            **{checkpoint.BUFFER: ocp.args.StandardSave(buffer)}))
        mngr.wait_until_finished()
    checkpoint.write_config_json(run_dir, cfg)
    return sorted({len(x.sharding.device_set) for x in jax.tree.leaves(state.env_state)})


def train_and_resume(env, cfg, root) -> dict:
    """train() on one device against train() split over two, stopped halfway and resumed
    (the restored state is placed on the mesh again); and root/one-half, a run the parent
    process (one device) trained halfway, resumed here on two (1 -> 2). Leaves root/two,
    half a run on two devices, for the parent to read and resume on one (2 -> 1). Their
    progress.csv rows, and the action of root/one-half's policy read here; and
    root/device-arrays, seed 0's initial state split over the two devices, saved as device
    arrays (`save_device_arrays`)."""
    import shutil
    from pathlib import Path

    import uavjax

    root = Path(root)
    training.train(cfg, root / "ref", progress=False, env=env, devices=1)
    half = dataclasses.replace(cfg, total_steps=cfg.total_steps // 2)
    training.train(half, root / "two", progress=False, env=env, devices=2)
    shutil.copytree(root / "two", root / "two-resumed")
    training.train(cfg, root / "two-resumed", resume=True, progress=False, env=env, devices=2)
    policy = uavjax.load_policy(root / "one-half")  # a one-device checkpoint, read on two
    action, _ = policy(np.full((1, policy.obs_size), 0.5, np.float32))
    training.train(cfg, root / "one-half", resume=True, progress=False, env=env, devices=2)
    initial = training.seed_state(training.shared_trainer(cfg, env, devices=2).init([0]), 0)
    return {"ref": rows(root / "ref"), "two": rows(root / "two-resumed"),
            "one_half": rows(root / "one-half"), "one_half_action": np.asarray(action).tolist(),
            "device_arrays": save_device_arrays(root / "device-arrays", initial, cfg)}


def main(parts: list[str]) -> None:
    """`parts`: "stub", "real" and "port ROOT" (one process for all: one JAX start, one
    import)."""
    if os.environ.get("UAVJAX_JAX_CACHE"):  # the tests' cache: one device's programs hit it
        jax.config.update("jax_compilation_cache_dir", os.environ["UAVJAX_JAX_CACHE"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    assert len(jax.devices()) == 2, jax.devices()
    out = {}
    if "stub" in parts:  # TINY, as the parent's and "port"'s runs: one compile each
        env = StubEnv(TINY.env)
        out["stub"] = {"envs": compare([0], env, TINY, chunks=3),  # one seed: its 8 envs split
                       "seeds": compare([0, 1], env, TINY, chunks=3)}  # two: one per device
    if "real" in parts:  # the real env's initial state split (its chunks: the stub's)
        from conftest import learning_config
        import uavjax.envs as envs

        cfg = learning_config("td3")  # the td3 learning run's (tests/test_training.py)
        out["real"] = {"envs": compare([0], envs.UAVNavEnv(cfg.env), cfg, chunks=0)}
    if "port" in parts:
        env = StubEnv(TINY.env)
        out["port"] = train_and_resume(env, TINY, parts[parts.index("port") + 1])
    try:
        training.check_devices(2, 3, 9)
    except ValueError as err:
        out["refused"] = str(err)
    print("RESULT " + json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
