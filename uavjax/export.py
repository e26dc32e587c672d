"""A trained policy as an ONNX model, for onnxruntime and other tools outside JAX.

    python -m uavjax.export RUN_DIR --out policy.onnx [--overwrite]
    python -m uavjax.export 3DDC-D-s2 --out policy.onnx      (a shipped agent, uavjax.zoo)

The model is the deterministic policy of `load_policy(RUN_DIR)` (the latest checkpoint),
converted by jax2onnx with a dynamic batch dimension "batch":

- inputs: `obs` (batch, 26) float32 (uavjax.envs.observation, the env's unscaled values:
  the net scales them), and for an LSTM actor its carry as `carry_c`, `carry_h`
  (batch, 32), zeros at every episode start;
- outputs: `action` (batch, 3) in [-1, 1] (what `env.step` takes), and for an LSTM actor the
  next carry `next_carry_c`, `next_carry_h`, fed back as the next step's carry.

The observation layout, the action's meaning, the run's approach, the sensor faults and the
dynamics ranges it trained with (uavjax.envs.faults, uavjax.envs.dynamics; empty: the
nominal vehicle) and its whole config are in the model's metadata
(`metadata_props`). The model's matmuls are float32 also for a run trained with
`--matmul-dtype bfloat16` (an MLP actor's JAX policy then rounds its matmul operands to
bfloat16; the two differ by about 1e-3 in the action). Needs the `export` extra:
`pip install -e ".[export]"`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from uavjax import cli, paths, zoo
from uavjax.checkpoint import CheckpointError
from uavjax.errors import UsageError

CARRY_NAMES = ("carry_c", "carry_h")  # flax's LSTM carry is (c, h)


def to_onnx(policy):
    """The ONNX ModelProto of a loaded `uavjax.policy.Policy`."""
    import jax
    import jax2onnx

    from uavjax.agents.config import approach_of
    from uavjax.envs import dynamics, faults, observation

    carry = policy.initial_carry((1,))
    leaves, treedef = jax.tree.flatten(carry)
    if len(leaves) not in (0, len(CARRY_NAMES)):
        raise ValueError(f"unexpected policy carry with {len(leaves)} arrays")
    carry_names = CARRY_NAMES[:len(leaves)]

    def fn(obs, *carry_leaves):
        action, next_carry = policy.apply(policy.params, obs,
                                          jax.tree.unflatten(treedef, list(carry_leaves)))
        return (action, *jax.tree.leaves(next_carry))

    shapes = [("batch", policy.obs_size)] + [("batch", x.shape[-1]) for x in leaves]
    model = jax2onnx.to_onnx(fn, shapes, model_name="uavjax_policy",
                             input_names=["obs", *carry_names],
                             output_names=["action", *(f"next_{n}" for n in carry_names)])
    meta = {
        "approach": approach_of(policy.config),
        "observation": json.dumps(observation.names(policy.config.env.num_beams)),
        "action": "[-1, 1]^3: forward speed, climb rate, yaw change (uavjax UAVNavEnv.command)",
        "carry": "zeros at every episode start; next_carry_* fed back" if leaves else "none",
        "sensor_faults": json.dumps({k: getattr(policy.config.env, k)
                                     for k in faults.FIELDS}),
        "dynamics_randomisation": json.dumps(dynamics.ranges(policy.config.env)),
        "config": json.dumps(policy.config.to_json()),
    }
    for key, value in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    return model


def export(run_dir: str | Path, out: str | Path, overwrite: bool = False) -> Path:
    """Write the ONNX model of the run's latest policy to `out`; returns `out`. Raises
    UsageError (one line) for an unusable run directory or output, or an existing `out`
    without `overwrite`."""
    out = Path(out)
    try:
        run_dir = zoo.resolve(run_dir)
    except CheckpointError as err:
        raise UsageError(str(err)) from None
    if out.is_dir():
        raise UsageError(f"--out {out} is a folder; name the .onnx file to write")
    paths.check_writable_dir(out.parent, "output folder")
    if out.exists() and not overwrite:
        raise UsageError(f"{out} exists; pass --overwrite to replace it")
    try:
        import onnx
    except ImportError:
        raise UsageError('ONNX export needs the export extra: pip install -e ".[export]"'
                         ) from None
    from uavjax.policy import load_policy

    model = to_onnx(load_policy(run_dir))
    onnx.checker.check_model(model)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    onnx.save(model, str(tmp))
    tmp.replace(out)  # atomic: a killed export leaves no half-written model
    return out


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="python -m uavjax.export", description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                        help="a training run (its latest checkpoint) or a shipped agent's "
                             "name")
    parser.add_argument("--out", type=Path, default=None,
                        help="the .onnx file to write (default RUN_DIR/policy.onnx; for a "
                             "shipped agent NAME.onnx)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing file")
    args = parser.parse_args(argv)
    default = (args.run_dir / "policy.onnx" if args.run_dir.is_dir()
               else Path(f"{args.run_dir.name}.onnx"))
    out = cli.run(parser.prog, export, args.run_dir, args.out or default, args.overwrite)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
