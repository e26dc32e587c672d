"""Run by tests/test_sharding.py in a subprocess with two forced CPU devices
(XLA_FLAGS=--xla_force_host_platform_device_count=2): training chunks and an evaluation
split over two devices, and the real env's initial state, saved for the parent process to
compare with its single-device references (`compare`); runs trained and resumed on two
devices. Prints JSON.

The references are the parent's: the persistent compilation cache keys a program by the
devices of its process too, so a single-device program compiled here would not be read
from the parent's entries but compiled again."""

import dataclasses
import json
import os
import sys

import jax
import numpy as np

from stub_env import TINY, StubEnv
from uavjax import sharding, training


def max_diff(a, b) -> float:
    """The largest absolute difference between the leaves of two trees (or leaf lists)."""
    a, b = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(a) == len(b), (len(a), len(b))
    return max(float(np.max(np.abs(np.asarray(x, np.float64) - np.asarray(y, np.float64))))
               if np.size(x) else 0.0 for x, y in zip(a, b))


def joined(parts):
    """Per-seed states or evaluations (each with a seed axis of one) as one of all seeds."""
    return training.stack_states([training.seed_state(x, 0) for x in parts])


def split(seeds, env, cfg, chunks, path) -> dict:
    """`seeds` on two devices: their initial state, then `chunks` chunks (0: the initial
    state alone) and their evaluation. The arrays go to `path` (an npz of leaf lists:
    "init", "params", "obs", "done", "eval_return", "eval_success"); the returned dict
    says how they are split, and the seeds and chunks (what `compare` runs again)."""
    two = training.shared_trainer(cfg, env, devices=2)  # train()'s own trainer
    b = two.init(seeds)
    shards = {len(x.sharding.device_set) for x in jax.tree.leaves(b.env_state) if x.size}
    report = {"seeds": list(seeds), "chunks": chunks,
              "split_axis": sharding.split_axis(two.mesh, len(seeds), cfg.num_envs),
              "env_state_devices": sorted(shards),
              "obs_shard_shape": list(b.env_state.obs.addressable_shards[0].data.shape)}
    arrays = {"init": [np.asarray(x) for x in jax.tree.leaves(b)]}  # the chunks donate b
    if chunks:
        for _ in range(chunks):
            b, out = two.chunk(b)
        arrays |= {"params": jax.tree.leaves(b.params), "obs": [b.env_state.obs],
                   "done": [out["done"]]}
        report["sharded_after"] = len(b.env_state.obs.sharding.device_set)
        ev = two.evaluate(b.params.actor, two.eval_keys(seeds))
        arrays |= {"eval_return": [ev.ret], "eval_success": [ev.success]}
    np.savez(path, **{f"{k}.{i}": np.asarray(x) for k, xs in arrays.items()
                      for i, x in enumerate(xs)})
    return report


def compare(env, cfg, split_report, path) -> dict:
    """`split`'s run (its report, and its arrays at `path`) against each of its seeds alone
    on one device, run here for as many chunks (a group's seed k is its one-seed run:
    tests/test_seeds.py): `split_report` with how far apart they end."""
    seeds, chunks = split_report["seeds"], split_report["chunks"]
    with np.load(path) as saved:
        names = [n.rsplit(".", 1)[0] for n in saved.files]
        b = {k: [saved[f"{k}.{i}"] for i in range(names.count(k))] for k in set(names)}
    one = training.shared_trainer(cfg, env, devices=1)
    a = [one.init([s]) for s in seeds]
    report = {**split_report, "init": max_diff(joined(a), b["init"])}
    if not chunks:
        return report
    for _ in range(chunks):
        a, out_a = zip(*[one.chunk(x) for x in a])
    params = joined([x.params for x in a])
    report["params"] = max_diff(params, b["params"])
    report["params_scale"] = max(float(np.max(np.abs(x))) for x in jax.tree.leaves(params))
    report["obs"] = max_diff(joined([x.env_state.obs for x in a]), b["obs"])
    done = np.concatenate([o["done"] for o in out_a], axis=1)  # (steps, seeds, envs)
    report["done_equal"] = bool(np.array_equal(done, b["done"][0]))
    report["learned"] = float(out_a[0]["learned"])
    ev_a = joined([one.evaluate(x.params.actor, one.eval_keys([s])) for x, s in zip(a, seeds)])
    report["eval_return"] = max_diff(ev_a.ret, b["eval_return"])
    report["eval_success_equal"] = bool(np.array_equal(ev_a.success, b["eval_success"][0]))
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
    """train() split over two devices, stopped halfway and resumed (the restored state is
    placed on the mesh again), as root/two-resumed, for the parent's one-device run root/ref;
    and root/one-half, a run the parent trained halfway on one device, resumed here on two
    (1 -> 2). Leaves root/two, half a run on two devices, for the parent to read and resume
    on one (2 -> 1). Their progress.csv rows, and the action of root/one-half's policy read
    here; and root/device-arrays, seed 0's initial state split over the two devices, saved
    as device arrays (`save_device_arrays`)."""
    import shutil

    import uavjax

    half = dataclasses.replace(cfg, total_steps=cfg.total_steps // 2)
    training.train(half, root / "two", progress=False, env=env, devices=2)
    shutil.copytree(root / "two", root / "two-resumed")
    training.train(cfg, root / "two-resumed", resume=True, progress=False, env=env, devices=2)
    policy = uavjax.load_policy(root / "one-half")  # a one-device checkpoint, read on two
    action, _ = policy(np.full((1, policy.obs_size), 0.5, np.float32))
    training.train(cfg, root / "one-half", resume=True, progress=False, env=env, devices=2)
    initial = training.seed_state(training.shared_trainer(cfg, env, devices=2).init([0]), 0)
    return {"two": rows(root / "two-resumed"), "one_half": rows(root / "one-half"),
            "one_half_action": np.asarray(action).tolist(),
            "device_arrays": save_device_arrays(root / "device-arrays", initial, cfg)}


def real_config():
    """The real env's config split here: the td3 learning run's (tests/test_training.py),
    whose single-device initial state the parent reads from that run's cache entry."""
    from conftest import learning_config

    return learning_config("td3")


STUB = {"envs": [0], "seeds": [0, 1]}
"""The stub's two splits: one seed, its 8 envs split; two seeds, one per device."""


def main(root: str) -> None:
    """Everything above in one process (one JAX start, one import), its arrays under
    `root`."""
    from pathlib import Path

    import uavjax.envs as envs

    if os.environ.get("UAVJAX_JAX_CACHE"):  # the tests' cache (for a second suite)
        jax.config.update("jax_compilation_cache_dir", os.environ["UAVJAX_JAX_CACHE"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    assert len(jax.devices()) == 2, jax.devices()
    root, env = Path(root), StubEnv(TINY.env)
    out = {"stub": {k: split(seeds, env, TINY, 3, root / f"stub-{k}.npz")
                    for k, seeds in STUB.items()}}
    # the real env's initial state alone (the chunks that step a split state: the stub's)
    cfg = real_config()
    out["real"] = split([0], envs.UAVNavEnv(cfg.env), cfg, 0, root / "real.npz")
    out["port"] = train_and_resume(env, TINY, root)
    try:
        training.check_devices(2, 3, 9)
    except ValueError as err:
        out["refused"] = str(err)
    print("RESULT " + json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1])
