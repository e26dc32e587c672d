"""Atomic orbax checkpoints of a run: the TrainingState keyed by tree path, the actor, the
config.

Layout of a run directory:
    config.json          the TrainConfig (human-readable copy)
    checkpoints/<step>/  orbax items: `state` (every leaf of the TrainingState but the
                         replay buffer, keyed by its path, e.g. "params.actor.params.Dense_0
                         .kernel"), `buffer` (the replay buffer, likewise), `policy` (the
                         actor params, all `load_policy` reads) and `config` (JSON)
    progress.csv, episodes.csv, tb/   logs (uavjax.runlog)

A group of seeds (`train.py --seeds`) is a folder of such run directories, seed<S>/.

orbax writes each step to a temporary folder and renames it when complete, so a run killed
while saving keeps its previous checkpoint. Two steps are kept (every step with
`keep_checkpoints`); only the latest keeps its replay buffer (the bulk of a checkpoint:
250 MB at the defaults): once a new step is complete, the older ones' `buffer` items are
deleted, so they still hold the params, optimiser and env states and the policy. Leaves are
keyed by path, not position: a checkpoint written before a field was added to the state
restores, the new field taking its initial value (and `restore_state` says which). They are
written as host (numpy) arrays, so a checkpoint names no devices (a run trained on N devices
restores on any number).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import shutil
from pathlib import Path
from typing import Any, Sequence

import jax
import numpy as np
import orbax.checkpoint as ocp

from uavjax.agents.config import TrainConfig
from uavjax.configtree import diff, flag
from uavjax.errors import UsageError

# The fields that --resume may change (none touches the training state).
RESUMABLE = ("total_steps", "keep_checkpoints", "stop_success", "stop_evals")
# The item of the state's subtree `buffer`, which only the latest checkpoint keeps.
BUFFER = "buffer"


class CheckpointError(UsageError):
    """A missing, corrupt or mismatched checkpoint (the message is one line)."""


class CheckpointWriteError(RuntimeError):
    """A checkpoint could not be written (a full disk, say); the previous one is intact."""


def _manager(run_dir: Path, create: bool, keep_all: bool = False) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=None if keep_all else 2, create=create)
    return ocp.CheckpointManager((run_dir / "checkpoints").absolute(), options=options)


def seed_dir(group_dir: str | Path, seed: int) -> Path:
    """The run directory of seed `seed` in a group."""
    return Path(group_dir) / f"seed{seed}"


def group_seeds(group_dir: str | Path) -> list[int]:
    """The seeds of the group in `group_dir` (its seed<S>/ run directories), sorted; [] when
    it is not a group."""
    root = Path(group_dir)
    found = [int(p.name[4:]) for p in root.glob("seed*")
             if p.name[4:].isdigit() and (p / "config.json").is_file()] if root.is_dir() else []
    return sorted(found)


def no_checkpoint(run_dir: str | Path) -> CheckpointError:
    """"no checkpoint in RUN", pointing at the seeds' runs where RUN is a group's folder."""
    seeds = group_seeds(run_dir)
    hint = (f": it holds a group of seeds {', '.join(map(str, seeds))}; give one seed's run, "
            f"e.g. {seed_dir(run_dir, seeds[0])}") if seeds else ""
    return CheckpointError(f"no checkpoint in {run_dir}{hint}")


def latest_step(run_dir: str | Path) -> int | None:
    """The step of the run's latest complete checkpoint (None: none)."""
    steps = all_steps(run_dir)
    return steps[-1] if steps else None


def common_step(run_dirs: Sequence[str | Path]) -> int | None:
    """The newest step that every run of `run_dirs` (a group's seeds) has reached, where a
    group resumes and fine-tunes from: a group stopped between two seeds' checkpoints has a
    seed one step ahead. None if a run holds no checkpoint."""
    held = [latest_step(d) for d in run_dirs]
    return None if None in held else min(held)


def all_steps(run_dir: str | Path) -> list[int]:
    """The steps of the run's complete checkpoints, in order."""
    path = Path(run_dir) / "checkpoints"
    if not path.is_dir():
        return []
    with _manager(Path(run_dir), create=False) as mngr:
        return sorted(mngr.all_steps())


def path_key(path: tuple) -> str:
    """A tree path as a dotted name: ".params.actor['params']" -> "params.actor.params"."""
    parts = []
    for entry in path:
        for attr in ("name", "key", "idx"):
            if hasattr(entry, attr):
                parts.append(str(getattr(entry, attr)))
                break
        else:
            parts.append(str(entry))
    return ".".join(parts)


def keyed(tree: Any) -> dict[str, Any]:
    """{path key: leaf} of a pytree (zero-size leaves, which orbax refuses, left out)."""
    return {path_key(p): leaf for p, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]
            if np.size(leaf)}


def _split(state: Any) -> tuple[dict, dict]:
    """(the state's leaves but the buffer, the buffer's leaves), keyed by path."""
    leaves = keyed(state)
    buffer = {k: v for k, v in leaves.items() if k.split(".")[0] == BUFFER}
    return {k: v for k, v in leaves.items() if k not in buffer}, buffer


def save(run_dir: str | Path, step: int, state: Any, actor_params: Any,
         config: TrainConfig, prune: bool = True) -> None:
    """Write checkpoint `step` (blocking until complete on disk), then (with `prune`) drop
    the replay buffer of the older one. A failed write is a one-line CheckpointWriteError.
    (A group of seeds saves every seed first and prunes after, `prune_buffers`, so that a
    kill between two seeds' saves leaves a step that every seed holds with its buffer.)"""
    run_dir = Path(run_dir)
    # host (numpy) copies: the checkpoint names no devices, and orbax writes a host array
    # with less work per leaf than a device one
    rest, buffer = jax.tree.map(np.asarray, _split(state))
    try:
        with _quiet_orbax(), _manager(run_dir, True, config.keep_checkpoints) as mngr:
            items = dict(state=ocp.args.StandardSave(rest),
                         policy=ocp.args.StandardSave(jax.tree.map(np.asarray, actor_params)),
                         config=ocp.args.JsonSave(config.to_json()))
            if buffer:
                items[BUFFER] = ocp.args.StandardSave(buffer)
            mngr.save(step, args=ocp.args.Composite(**items))
            mngr.wait_until_finished()
    except Exception as err:
        for tmp in (run_dir / "checkpoints").glob(f"{step}.orbax-checkpoint-tmp*"):
            shutil.rmtree(tmp, ignore_errors=True)  # the half-written step frees its space
        last = latest_step_or_none(run_dir)
        raise CheckpointWriteError(
            f"writing checkpoint {step} in {run_dir} failed ({_cause(err)}); the last "
            f"complete checkpoint is step {last}") from None
    if prune:
        prune_buffers(run_dir, step)


def prune_buffers(run_dir: str | Path, keep: int) -> None:
    """Delete the replay buffer of every checkpoint but step `keep`."""
    root = Path(run_dir) / "checkpoints"
    for path in root.iterdir() if root.is_dir() else ():
        if path.name.isdigit() and int(path.name) != keep:
            shutil.rmtree(path / BUFFER, ignore_errors=True)


def discard_after(run_dir: str | Path, step: int) -> None:
    """Delete the checkpoints newer than `step` (a group resumes at its seeds' common step)."""
    root = Path(run_dir) / "checkpoints"
    for path in root.iterdir() if root.is_dir() else ():
        if path.name.isdigit() and int(path.name) > step:
            shutil.rmtree(path)


@contextlib.contextmanager
def _quiet_orbax():
    """orbax logs a failed background write as several absl tracebacks before it raises;
    the raised error is reported in one line instead."""
    logger = logging.getLogger("absl")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def latest_step_or_none(run_dir: str | Path) -> int | None:
    """`latest_step`, or None where the checkpoints cannot even be listed (for messages)."""
    try:
        return latest_step(run_dir)
    except Exception:  # noqa: BLE001 (only for the error message)
        return None


def _any_devices() -> ocp.args.StandardRestore:
    """orbax's restore of an item as saved: host arrays (`save` writes those), or device
    arrays (checkpoints written before 2026-12-25) onto this process's first device where
    the devices they were saved from are not all here (a run trained on N devices reads on
    any number; `sharding.place_state` then splits it as this run does)."""
    return ocp.args.StandardRestore(
        fallback_sharding=jax.sharding.SingleDeviceSharding(jax.devices()[0]))


def _restore(run_dir: Path, item: str, args: Any, problem: str,
             step: int | None = None) -> tuple[int, Any]:
    """(step, item) of checkpoint `step` (default the latest); any orbax error becomes one
    CheckpointError line: "checkpoint <step> in <run_dir> <problem> (<error>)"."""
    held = all_steps(run_dir)
    if step is None:
        if not held:
            raise no_checkpoint(run_dir)
        step = held[-1]
    elif step not in held:
        raise CheckpointError(f"no checkpoint {step} in {run_dir} (its checkpoints: "
                              f"{', '.join(map(str, held)) or 'none'})")
    try:
        with _manager(run_dir, create=False) as mngr:
            return step, mngr.restore(step, args=ocp.args.Composite(**{item: args}))[item]
    except Exception as err:
        raise CheckpointError(f"checkpoint {step} in {run_dir} {problem} "
                              f"({_cause(err)})") from None


def read_config(run_dir: str | Path, step: int | None = None) -> TrainConfig:
    """The TrainConfig of checkpoint `step` (default the latest)."""
    run_dir = Path(run_dir)
    step, data = _restore(run_dir, "config", ocp.args.JsonRestore(), "is unreadable", step)
    try:
        return TrainConfig.from_json(data)
    except Exception as err:  # a config JSON that is not a TrainConfig
        raise CheckpointError(f"checkpoint {step} in {run_dir} is unreadable "
                              f"({_cause(err)})") from None


def check_resume(run_dir: str | Path, wanted: TrainConfig) -> None:
    """Refuse to resume `run_dir` as `wanted` unless its latest checkpoint was written with
    the same config but for the RESUMABLE fields: a run continues exactly as it began."""
    saved = read_config(run_dir)
    for name, old, new in diff(saved, wanted):
        if name not in RESUMABLE:
            raise CheckpointError(
                f"{run_dir} was trained with {name}={old!r}, not {new!r}; --resume takes the "
                f"run's options (only {', '.join(flag(n) for n in RESUMABLE)} may change)")


def restore_state(run_dir: str | Path, template: Any, report=print,
                  step: int | None = None) -> tuple[int, Any]:
    """The TrainingState of checkpoint `step` (default the latest), shaped like `template`;
    returns (step, state).

    Leaves are matched by path. A leaf the checkpoint lacks (a field added since it was
    written) keeps the template's value, and `report` gets one line naming it; a leaf of
    another shape or a checkpoint without its replay buffer is a CheckpointError.
    """
    run_dir = Path(run_dir)
    want_rest, want_buffer = _split(template)
    step, rest = _restore(run_dir, "state", _any_devices(),
                          "does not match this run or is corrupt", step)
    if not set(rest) & set(want_rest):
        raise CheckpointError(f"checkpoint {step} in {run_dir} keys its state by position (an "
                              "older uavjax) or is not a TrainingState: it cannot be resumed "
                              "(load_policy and eval.py still read its policy)")
    if want_buffer:
        _, buffer = _restore(run_dir, BUFFER, _any_devices(),
                             "holds no replay buffer or it is corrupt", step)
        rest = rest | buffer
    want = want_rest | want_buffer
    missing = sorted(set(want) - set(rest))
    for key in want.keys() & rest.keys():
        if np.shape(rest[key]) != np.shape(want[key]):
            raise CheckpointError(f"checkpoint {step} in {run_dir} has {key} of shape "
                                  f"{np.shape(rest[key])} where this run has "
                                  f"{np.shape(want[key])}")
    if missing:
        report(f"checkpoint {step} in {run_dir} predates {_fields(missing)}: "
               f"{'it starts' if len(missing) == 1 else 'they start'} from the initial value")

    def pick(path, leaf):
        key = path_key(path)
        if key in rest and np.size(leaf):
            return np.asarray(rest[key], dtype=np.asarray(leaf).dtype)
        return leaf

    return step, jax.tree_util.tree_map_with_path(pick, template)


# Fields that fix the shapes of the networks and optimiser states (what `init_from` takes).
NETWORK_FIELDS = ("algo", "net", "lstm_size", "mlp_hidden")


def learner_source_config(run_dir: str | Path) -> TrainConfig:
    """The config of a run to fine-tune from; one CheckpointError line if there is none."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise CheckpointError(f"cannot start from {run_dir}: run directory not found")
    return read_config(run_dir)


def check_learner_source(run_dir: str | Path, wanted: TrainConfig) -> None:
    """Refuse to fine-tune `wanted` from a run of another algorithm, network or width (its
    envs, world and replay settings may differ)."""
    saved = learner_source_config(run_dir)
    for name in NETWORK_FIELDS:
        if getattr(saved, name) != getattr(wanted, name):
            option = f"{flag(name)} {getattr(saved, name)}"
            raise CheckpointError(f"cannot start from {run_dir}: it was trained with {name}="
                                  f"{getattr(saved, name)!r}, not {getattr(wanted, name)!r} "
                                  f"(give {option})")


def restore_learner(run_dir: str | Path, template: Any,
                    step: int | None = None) -> tuple[int, Any]:
    """(step, learner) of the run's checkpoint `step` (default the latest), `template` being
    {"params": ..., "opt": ...} of a fresh TrainingState; every leaf must be there, of its
    shape."""
    def missing(line: str):
        raise CheckpointError(f"cannot start from {run_dir}: {line}")

    return restore_state(run_dir, template, report=missing, step=step)


def restore_policy(run_dir: str | Path, template: Any, step: int | None = None) -> Any:
    """The actor params of checkpoint `step` (default the latest), checked against
    `template`'s shapes."""
    run_dir = Path(run_dir)
    _, params = _restore(run_dir, "policy", _any_devices(), "is unreadable", step)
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


def size_bytes(run_dir: str | Path) -> dict[int, int]:
    """{step: bytes on disk} of the run's checkpoints."""
    root = Path(run_dir) / "checkpoints"
    return {int(p.name): sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
            for p in root.iterdir() if p.name.isdigit()} if root.is_dir() else {}


def _fields(keys: list[str]) -> str:
    """The state fields behind missing leaf keys, e.g. "ep_return" or "params.log_alpha"."""
    heads = sorted({k.rsplit(".", 1)[0] if k.count(".") > 1 else k for k in keys})
    return ", ".join(heads[:4]) + (", ..." if len(heads) > 4 else "")


def _cause(err: BaseException) -> str:
    """`Type: first line` of an error, following orbax's wrapping to the OS error."""
    seen = err
    while seen.__cause__ is not None or seen.__context__ is not None:
        if isinstance(seen, OSError):
            break
        seen = seen.__cause__ or seen.__context__
    err = seen if isinstance(seen, OSError) else err
    text = str(err).strip().splitlines()
    code = re.search(r"os_error_code='(\d+)'", str(err))  # tensorstore's wording of an OS error
    if code:
        return f"{os.strerror(int(code.group(1)))} (errno {code.group(1)})"
    return f"{type(err).__name__}: {text[0][:200] if text else ''}"
