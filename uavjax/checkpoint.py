"""Atomic orbax checkpoints of a run: the whole TrainingState, the actor alone, the config.

Layout of a run directory:
    config.json          the TrainConfig (human-readable copy)
    checkpoints/<step>/  orbax: `state` (every leaf of the TrainingState), `policy` (actor
                         params, all `load_policy` reads) and `config` (JSON)
    progress.csv, episodes.csv, tb/   logs (uavjax.runlog)

orbax writes each step to a temporary folder and renames it when complete, so a run killed
while saving keeps its previous checkpoint.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from uavjax.agents.config import TrainConfig

# Fields that fix the shapes of the TrainingState: a checkpoint must agree on all of them.
SHAPE_FIELDS = ("algo", "net", "seq_len", "burn_in", "lstm_size", "mlp_hidden", "num_envs",
                "buffer_size", "batch_size", "scenario", "task", "env_overrides")


class CheckpointError(ValueError):
    """A missing, corrupt or mismatched checkpoint (the message is one line)."""


def _manager(run_dir: Path, create: bool) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=2, create=create)
    return ocp.CheckpointManager((run_dir / "checkpoints").absolute(), options=options)


def latest_step(run_dir: str | Path) -> int | None:
    path = Path(run_dir) / "checkpoints"
    if not path.is_dir():
        return None
    with _manager(Path(run_dir), create=False) as mngr:
        return mngr.latest_step()


def save(run_dir: str | Path, step: int, state: Any, actor_params: Any,
         config: TrainConfig) -> None:
    """Write checkpoint `step` (blocking until it is complete on disk)."""
    run_dir = Path(run_dir)
    # orbax refuses zero-size arrays (mjx.Data has some); restore takes them from the template.
    leaves = {str(i): leaf for i, leaf in enumerate(jax.tree.leaves(state)) if np.size(leaf)}
    with _manager(run_dir, create=True) as mngr:
        mngr.save(step, args=ocp.args.Composite(
            state=ocp.args.StandardSave(leaves),
            policy=ocp.args.StandardSave(actor_params),
            config=ocp.args.JsonSave(config.to_json())))
        mngr.wait_until_finished()


def _restore(run_dir: Path, item: str, args: Any, problem: str) -> tuple[int, Any]:
    """(step, item) of the latest checkpoint; any orbax error becomes one CheckpointError
    line: "checkpoint <step> in <run_dir> <problem> (<error>)"."""
    step = latest_step(run_dir)
    if step is None:
        raise CheckpointError(f"no checkpoint in {run_dir}")
    try:
        with _manager(run_dir, create=False) as mngr:
            return step, mngr.restore(step, args=ocp.args.Composite(**{item: args}))[item]
    except Exception as err:
        raise CheckpointError(f"checkpoint {step} in {run_dir} {problem} "
                              f"({type(err).__name__}: {_first_line(err)})") from None


def read_config(run_dir: str | Path) -> TrainConfig:
    """The TrainConfig of the run's latest checkpoint."""
    run_dir = Path(run_dir)
    step, data = _restore(run_dir, "config", ocp.args.JsonRestore(), "is unreadable")
    try:
        return TrainConfig.from_json(data)
    except Exception as err:  # a config JSON that is not a TrainConfig
        raise CheckpointError(f"checkpoint {step} in {run_dir} is unreadable "
                              f"({type(err).__name__}: {_first_line(err)})") from None


def check_compatible(saved: TrainConfig, wanted: TrainConfig, run_dir: str | Path) -> None:
    """Refuse a checkpoint written by another algorithm, network or shape."""
    # Through JSON both, so that a tuple and the list it was saved as compare equal.
    saved_json, wanted_json = (json.loads(json.dumps(c.to_json())) for c in (saved, wanted))
    for name in SHAPE_FIELDS:
        if saved_json[name] != wanted_json[name]:
            raise CheckpointError(
                f"checkpoint in {run_dir} was written with {name}={saved_json[name]!r}, "
                f"not {wanted_json[name]!r} (algo {saved.algo}, net {saved.net})")


def restore_state(run_dir: str | Path, template: Any) -> tuple[int, Any]:
    """The latest TrainingState, shaped like `template`; returns (step, state)."""
    run_dir = Path(run_dir)
    leaves, treedef = jax.tree.flatten(template)
    abstract = {str(i): jax.ShapeDtypeStruct(np.shape(x), x.dtype)
                for i, x in enumerate(leaves) if np.size(x)}
    step, saved = _restore(run_dir, "state", ocp.args.StandardRestore(abstract),
                           "does not match this run or is corrupt")
    restored = [saved[str(i)] if np.size(x) else x for i, x in enumerate(leaves)]
    for a, b in zip(restored, leaves):
        if np.shape(a) != np.shape(b):
            raise CheckpointError(f"checkpoint {step} in {run_dir} has a state entry of shape "
                                  f"{np.shape(a)} where this run has {np.shape(b)}")
    return step, jax.tree.unflatten(treedef, restored)


def restore_policy(run_dir: str | Path, template: Any) -> Any:
    """The actor params of the latest checkpoint, checked against `template`'s shapes."""
    run_dir = Path(run_dir)
    _, params = _restore(run_dir, "policy", ocp.args.StandardRestore(), "is unreadable")
    want = jax.tree.map(np.shape, template)
    got = jax.tree.map(np.shape, params)
    if jax.tree.structure(want) != jax.tree.structure(got) or want != got:
        raise CheckpointError(f"the actor in {run_dir} does not match its config's network")
    return jax.tree.map(lambda t, p: np.asarray(p, dtype=t.dtype), template, params)


def write_config_json(run_dir: str | Path, config: TrainConfig) -> None:
    path = Path(run_dir) / "config.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(config.to_json(), indent=2) + "\n")
    tmp.replace(path)


def _first_line(err: Exception) -> str:
    text = str(err).strip().splitlines()
    return text[0][:200] if text else ""
