"""Benchmarks: `python benchmarks/bench.py env|learner|seeds|devices|matmul|compare|policy`.

`env` times the batched environment (vmap + time limit + auto-reset, lidar and wind on,
random actions) and splits one control step into its parts: the `mjx.step` physics alone,
the low-level controller and drag on top of it, and the 20-beam lidar scan.

`learner` times the jitted training chunk of each approach at the training defaults
(`TrainConfig`): transitions/s and gradient updates/s while training, and the same chunk
with no updates (acting + env + replay insert) to split the cost; then the FLOPs of one
update (XLA's cost analysis) and the learner's GFLOP/s as a fraction of this machine's
matmul peak (measured here, at one update's matmul shape and at a large one). With
`--matmul-dtype float32 bfloat16` it does so for both matmul dtypes of the MLP layers
(`TrainConfig.matmul_dtype`), each against the peak of its own kind of matmul (bfloat16
operands, float32 results).

`seeds` times the training chunk of one approach with 1, 2, 4 seeds on the seed axis
(`train.py --seeds`) against the same seeds trained one after another.

`devices` times the training chunk on one device and split over all devices
(uavjax.sharding); on a CPU, force devices with
`XLA_FLAGS=--xla_force_host_platform_device_count=2` (they share the same cores).

`matmul` times the three kinds of matmul at an update's shape and a large one: float32,
bfloat16 operands with a float32 result (`--matmul-dtype bfloat16`) and bfloat16 with a
bfloat16 result, with each one's error against float64, and whether the CPU lists native
bfloat16 arithmetic (`networks.native_bfloat16`): whether bfloat16 pays on this CPU.

`compare` times the training chunks of two configs given as train.py options (A, B), both
compiled in one process and run chunk by chunk alternately (ABAB..., then BABA...), and
prints each one's median rate and B / A: on a VM whose speed drifts by ±20 % within
minutes, the way to see a 10 % difference that separate runs cannot.

`policy` times one step of the deterministic policy per approach: the jitted JAX policy
(`load_policy`) against its ONNX export in onnxruntime (python -m uavjax.export), at
batch 1 (one drone, as on a vehicle) and batch 64.
"""

from __future__ import annotations

import platform
import time
from typing import Callable

from uavjax import cli
from uavjax.agents.config import APPROACHES, MATMUL_DTYPES


def _timed(fn: Callable, *args, repeats: int) -> float:
    """Seconds per call of a jitted `fn`, after two warm-up calls (compile, then steady)."""
    import jax

    for _ in range(2):
        jax.block_until_ready(fn(*args))
    start = time.perf_counter()
    for _ in range(repeats):
        out = fn(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - start) / repeats


def _latency(fn: Callable, repeats: int) -> float:
    """Seconds per blocking call of `fn` (after warm-up calls)."""
    for _ in range(10):
        fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def _warm_state(trainer, seeds: list[int]):
    """A training state of these seeds after two warm-up chunks (compile, then fill the
    buffer past one sequence), waited for."""
    import jax

    ts = trainer.init(seeds)
    for _ in range(2):
        ts, _ = trainer.chunk(ts)
    return jax.block_until_ready(ts)


def _chunk_seconds(trainer, seeds: list[int], chunks: int) -> float:
    """Seconds per training chunk of `trainer` with these seeds on the seed axis, after two
    warm-up chunks (`_warm_state`)."""
    import jax

    ts = _warm_state(trainer, seeds)
    start = time.perf_counter()
    for _ in range(chunks):
        ts, _ = trainer.chunk(ts)
    jax.block_until_ready(ts)
    return (time.perf_counter() - start) / chunks


def bench_env(num_envs: int, steps: int, scenario: int, repeats: int) -> dict:
    """Control and physics steps per second for `num_envs` envs, and the cost breakdown."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    import uavjax.envs as envs

    env = envs.make(scenario=scenario, task="nav", wind=True)
    batched = envs.wrap_for_training(env)
    state = jax.jit(batched.reset)(jax.random.split(jax.random.PRNGKey(0), num_envs))
    key = jax.random.PRNGKey(1)

    steps_of = envs.random_rollout(batched, num_envs, steps, lambda s: s.reward)
    rollout = jax.jit(lambda state, key: steps_of(state, key)[1])

    t_rollout = _timed(rollout, state, key, repeats=repeats) / steps
    data = state.pipeline_state
    mx, substeps = env.mjx_model, env.config.substeps
    p = env.controller_params
    hover = jnp.full((num_envs, env.mj_model.nu), p.mass * p.gravity / 4)

    @jax.jit
    def physics_only(data):
        def body(d, _):
            return jax.vmap(lambda x: mjx.step(mx, x))(d.replace(ctrl=hover)), None
        return jax.lax.scan(body, data, None, length=substeps)[0].qpos

    zeros = jnp.zeros((num_envs, 3))
    cmd = jnp.tile(jnp.array([0.1, 0.0, 0.1]), (num_envs, 1))

    @jax.jit
    def controlled(data):
        sp = jax.vmap(env.setpoint)(data, cmd)
        return jax.vmap(env.physics)(data, *sp, zeros).qpos

    scan = jax.jit(jax.vmap(env.scan))
    t_phys = _timed(physics_only, data, repeats=repeats)
    t_ctrl = _timed(controlled, data, repeats=repeats)
    t_lidar = _timed(scan, data, repeats=repeats * 10)
    return {
        "num_envs": num_envs,
        "ctrl_steps_per_s": num_envs / t_rollout,
        "physics_steps_per_s": num_envs * substeps / t_rollout,
        "ms_per_ctrl_step": 1e3 * t_rollout,
        "ms_mjx_step": 1e3 * t_phys,
        "ms_controller_drag": 1e3 * max(t_ctrl - t_phys, 0.0),
        "ms_lidar": 1e3 * t_lidar,
        "ms_rest": 1e3 * max(t_rollout - t_ctrl - t_lidar, 0.0),
    }


def bench_learner(algo: str, net: str, num_envs: int, updates_per_step: int,
                  chunks: int, matmul_dtype: str = "float32") -> dict:
    """Training throughput of one approach: the chunk with and without its updates."""
    import dataclasses

    from uavjax import training
    from uavjax.agents.config import approach_config

    base = approach_config(algo=algo, net=net, num_envs=num_envs, learning_starts=0,
                           updates_per_step=updates_per_step, matmul_dtype=matmul_dtype)
    seconds = {u: _chunk_seconds(training.make_trainer(
        dataclasses.replace(base, updates_per_step=u)), [base.seed], chunks)
        for u in (updates_per_step, 0)}
    steps = base.chunk_steps
    t_all, t_env = seconds[updates_per_step], seconds[0]
    updates = updates_per_step * steps
    return {
        "approach": f"{algo}-{net}", "num_envs": num_envs, "updates_per_step": updates_per_step,
        "transitions_per_s": num_envs * steps / t_all,
        "updates_per_s": updates / t_all,
        "samples_per_s": updates * base.batch_size / t_all,
        "env_only_transitions_per_s": num_envs * steps / t_env,
        "update_only_per_s": updates / max(t_all - t_env, 1e-9),
    }


def _matmul_operands(n: int, k: int, m: int):
    import jax

    return (jax.random.normal(jax.random.PRNGKey(0), (n, k)),
            jax.random.normal(jax.random.PRNGKey(1), (k, m)))


def _matmul(result: str):
    import jax
    import jax.numpy as jnp

    return jax.jit(lambda a, b: jnp.dot(a, b, preferred_element_type=result))


def matmul_peak(n: int, k: int, m: int, repeats: int = 20, dtype: str = "float32",
                result: str = "float32") -> float:
    """GFLOP/s of an (n x k) @ (k x m) matmul, jitted, with operands of `dtype` and a
    `result` result (bfloat16 operands, float32 result: the matmul of
    `TrainConfig.matmul_dtype="bfloat16"`)."""
    a, b = (x.astype(dtype) for x in _matmul_operands(n, k, m))
    return 2 * n * k * m / _timed(_matmul(result), a, b, repeats=repeats) / 1e9


MATMUL_KINDS = {  # name -> (operand dtype, result dtype)
    "float32": ("float32", "float32"),
    "bfloat16 -> float32": ("bfloat16", "float32"),
    "bfloat16 -> bfloat16": ("bfloat16", "bfloat16"),
}


def bench_matmul(rows: list[int], repeats: int) -> list[dict]:
    """GFLOP/s of (rows x 512) @ (512 x 512) for each of `MATMUL_KINDS`, and the largest
    error against float64 (at 256 rows) relative to the largest entry."""
    import numpy as np

    a, b = _matmul_operands(256, 512, 512)
    exact = np.asarray(a, np.float64) @ np.asarray(b, np.float64)
    out = []
    for kind, (operand, result) in MATMUL_KINDS.items():
        row = {f"gflops_{n}": matmul_peak(n, 512, 512, repeats, operand, result)
               for n in rows}
        got = np.asarray(_matmul(result)(a.astype(operand), b.astype(operand)), np.float64)
        out.append(row | {"kind": kind,
                          "rel_error": float(np.abs(got - exact).max() / np.abs(exact).max())})
    return out


def update_flops(algo: str, net: str) -> float:
    """FLOPs of one gradient update at the defaults (XLA's count): a critic step, and an
    actor + target step every `policy_delay` of them (TD3; every one for SAC and DDPG)."""
    import jax

    from uavjax.agents.config import approach_config
    from uavjax.agents.learner import make_agent
    from uavjax.agents.replay import Transition

    cfg = approach_config(algo=algo, net=net)
    agent = make_agent(cfg)
    params, opt = jax.jit(agent.init)(jax.random.PRNGKey(0))
    b, t = cfg.batch_size // cfg.seq_len, cfg.sample_length
    z = lambda *shape: jax.numpy.zeros((b, t) + shape)  # noqa: E731
    seq = Transition(obs=z(agent.obs_size), action=z(3), reward=z(), terminal=z(),
                     next_obs=z(agent.obs_size), first=z(),
                     carry=agent.initial_carry((b, t)))
    args = (params, opt, seq, jax.random.PRNGKey(1))
    return (xla_flops(agent.critic_step, *args)
            + xla_flops(agent.actor_step, *args) / agent.policy_delay)


def xla_flops(fn: Callable, *args) -> float:
    """FLOPs of `fn(*args)` jitted, in XLA's cost analysis of the compiled program."""
    import jax

    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    return float((cost[0] if isinstance(cost, list) else cost)["flops"])


def bench_seeds(approach: str, seeds: list[int], chunks: int,
                matmul_dtype: str = "float32") -> list[dict]:
    """Transitions/s and updates/s of a chunk with S seeds on the seed axis, for each S."""
    from uavjax import training
    from uavjax.agents.config import approach_config

    cfg = approach_config(approach, learning_starts=0, matmul_dtype=matmul_dtype)
    trainer = training.make_trainer(cfg)
    rows = []
    for n in seeds:
        dt = _chunk_seconds(trainer, list(range(n)), chunks)
        rows.append({"seeds": n, "transitions_per_s": n * cfg.steps_per_chunk / dt,
                     "updates_per_s": n * cfg.chunk_steps * cfg.updates_per_step / dt})
    one = rows[0]["transitions_per_s"] / rows[0]["seeds"]
    for row in rows:
        row["vs_one_after_another"] = row["transitions_per_s"] / one
    return rows


def bench_compare(configs: dict, seeds: int, chunks: int, env=None) -> dict:
    """The training chunks of two TrainConfigs (`configs`: {name: config}), `seeds`
    seeds each, both compiled first and then run one chunk each in turn, the order reversed
    every round: each one's transitions/s (of its median chunk), the second's rate over the
    first's, and in how many rounds the second ran more transitions per second."""
    import statistics

    import jax

    from uavjax import training

    a, b = configs
    states, trainers, times = {}, {}, {a: [], b: []}
    for name, cfg in configs.items():
        trainers[name] = training.make_trainer(cfg, env)
        states[name] = _warm_state(trainers[name], list(range(seeds)))
    for i in range(chunks):
        for name in (a, b) if i % 2 == 0 else (b, a):
            start = time.perf_counter()
            states[name], _ = trainers[name].chunk(states[name])
            jax.block_until_ready(states[name])
            times[name].append(time.perf_counter() - start)
    per_s = {name: [seeds * cfg.steps_per_chunk / t for t in times[name]]
             for name, cfg in configs.items()}
    rate = {name: statistics.median(r) for name, r in per_s.items()}
    return {f"transitions_per_s_{a}": rate[a], f"transitions_per_s_{b}": rate[b],
            "ratio": rate[b] / rate[a],
            "rounds_faster": sum(rb > ra for ra, rb in zip(per_s[a], per_s[b])),
            "rounds": chunks}


def compare_config(prog: str, options: str):
    """The TrainConfig that train.py makes of these options in one string ("--algo sac
    --tau 0.05", "--preset randomised"), learning from the first transition; one-line exit
    2 on a bad option or value."""
    import shlex

    from uavjax import launch
    from uavjax.agents.config import PRESETS, TrainConfig

    parser = cli.Parser(prog=f"{prog} compare")
    parser.add_argument("--preset", choices=list(PRESETS))
    names = cli.add_config_arguments(parser, TrainConfig)
    try:
        words = shlex.split(options)
    except ValueError as e:  # an unclosed quote
        cli.fail(prog, f"cannot read the options {options!r}: {e}")
    args = parser.parse_args(words)
    given = cli.given_options(args, names)
    return cli.run(prog, launch.new_config, {"learning_starts": 0} | given, preset=args.preset)


def bench_devices(approach: str, seeds: int, num_envs: int, chunks: int) -> list[dict]:
    """Transitions/s of the training chunk on one device and split over all of them."""
    import jax

    from uavjax import training
    from uavjax.agents.config import approach_config

    cfg = approach_config(approach, learning_starts=0, num_envs=num_envs)
    rows = []
    for devices in sorted({1, len(jax.devices())}):
        trainer = training.make_trainer(cfg, devices=devices)
        dt = _chunk_seconds(trainer, list(range(seeds)), chunks)
        rows.append({"devices": devices, "transitions_per_s": seeds * cfg.steps_per_chunk / dt})
    for row in rows:
        row["vs_one_device"] = row["transitions_per_s"] / rows[0]["transitions_per_s"]
    return rows


def bench_policy(approach: str, batches: list[int], repeats: int) -> list[dict]:
    """Milliseconds per policy step: jitted JAX against onnxruntime (untrained params: the
    cost depends on the shapes only)."""
    import jax
    import numpy as np
    import onnxruntime

    from uavjax.agents.config import approach_config
    from uavjax.agents.learner import make_agent
    from uavjax.export import to_onnx
    from uavjax.policy import make_policy

    cfg = approach_config(approach)
    params, _ = make_agent(cfg).init(jax.random.PRNGKey(0))
    policy = make_policy(cfg, params.actor)
    session = onnxruntime.InferenceSession(to_onnx(policy).SerializeToString())
    names = [i.name for i in session.get_inputs()]
    rows = []
    for batch in batches:
        obs = np.random.default_rng(0).uniform(0, 3, (batch, policy.obs_size))
        obs = obs.astype(np.float32)
        carry = policy.initial_carry((batch,))
        feed = dict(zip(names, [obs] + [np.asarray(c) for c in jax.tree.leaves(carry)]))
        def jax_step():  # numpy in, numpy out, waited for: what a controller sees
            action, _ = policy(obs, carry)
            return np.asarray(action)

        jax_s, onnx_s = (_latency(f, repeats) for f in (jax_step,
                                                         lambda: session.run(None, feed)))
        rows.append({"approach": approach, "batch": batch, "jax_ms": 1e3 * jax_s,
                     "onnx_ms": 1e3 * onnx_s})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="benchmarks/bench.py", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    env_p = sub.add_parser("env", help="environment throughput")
    env_p.add_argument("--num-envs", type=cli.positive_int, nargs="+",
                       default=[64, 256, 1024, 4096])
    env_p.add_argument("--steps", type=cli.positive_int, default=20,
                       help="control steps per timed rollout")
    env_p.add_argument("--scenario", type=int, choices=(1, 2), default=2)
    env_p.add_argument("--repeats", type=cli.positive_int, default=3)
    learner_p = sub.add_parser("learner", help="training throughput of each approach")
    learner_p.add_argument("--approach", nargs="+", default=sorted(APPROACHES),
                           choices=sorted(APPROACHES))
    learner_p.add_argument("--num-envs", type=cli.positive_int, default=64)
    learner_p.add_argument("--updates-per-step", type=cli.positive_int, default=4)
    learner_p.add_argument("--chunks", type=cli.positive_int, default=4,
                           help="timed chunks (of 25 env steps) per measurement")
    learner_p.add_argument("--matmul-dtype", nargs="+", default=["float32"],
                           choices=MATMUL_DTYPES,
                           help="the MLP layers' matmul dtypes to time (TrainConfig)")
    seeds_p = sub.add_parser("seeds", help="the seed axis against one seed after another")
    seeds_p.add_argument("--approach", default="3DDC-D", choices=sorted(APPROACHES))
    seeds_p.add_argument("--seeds", type=cli.positive_int, nargs="+", default=[1, 2, 4],
                         help="seed counts to time (the first is the one-seed baseline)")
    seeds_p.add_argument("--chunks", type=cli.positive_int, default=4)
    seeds_p.add_argument("--matmul-dtype", default="float32", choices=MATMUL_DTYPES)
    devices_p = sub.add_parser("devices", help="one device against all (uavjax.sharding)")
    devices_p.add_argument("--approach", default="3DDC-D", choices=sorted(APPROACHES))
    devices_p.add_argument("--seeds", type=cli.positive_int, default=1)
    devices_p.add_argument("--num-envs", type=cli.positive_int, default=64)
    devices_p.add_argument("--chunks", type=cli.positive_int, default=4)
    matmul_p = sub.add_parser("matmul", help="float32 against bfloat16 matmuls")
    matmul_p.add_argument("--rows", type=cli.positive_int, nargs="+", default=[256, 2048])
    matmul_p.add_argument("--repeats", type=cli.positive_int, default=30)
    compare_p = sub.add_parser("compare", help="two training configs, alternated in one "
                               "process")
    compare_p.add_argument("--a", default="", help="train.py options of A in one string "
                           "(default: none, the defaults)")
    compare_p.add_argument("--b", required=True, help="train.py options of B in one string, "
                           "e.g. \"--batch-size 512 --updates-per-step 2\"")
    compare_p.add_argument("--seeds", type=cli.positive_int, default=3,
                           help="seeds on the seed axis of each")
    compare_p.add_argument("--chunks", type=cli.positive_int, default=12,
                           help="timed chunks of each, alternated")
    policy_p = sub.add_parser("policy", help="policy step latency: JAX against ONNX")
    policy_p.add_argument("--approach", nargs="+", default=sorted(APPROACHES),
                          choices=sorted(APPROACHES))
    policy_p.add_argument("--batch", type=cli.positive_int, nargs="+", default=[1, 64])
    policy_p.add_argument("--repeats", type=cli.positive_int, default=2000)
    args = parser.parse_args(argv)
    if args.what == "devices":
        import jax

        print(f"uavjax devices benchmark: {args.approach}, {args.seeds} seed(s) x "
              f"{args.num_envs} envs, training defaults, scenario 2; {_machine()}, "
              f"{len(jax.devices())} devices")
        for row in bench_devices(args.approach, args.seeds, args.num_envs, args.chunks):
            print(f"devices {row['devices']}: {row['transitions_per_s']:,.0f} transitions/s "
                  f"({row['vs_one_device']:.2f}x one device)", flush=True)
        return 0
    if args.what == "policy":
        import onnxruntime

        print(f"uavjax policy benchmark: ms per step, deterministic policy; {_machine()}, "
              f"onnxruntime {onnxruntime.__version__} (CPU)")
        for name in args.approach:
            for row in bench_policy(name, args.batch, args.repeats):
                ratio = row["jax_ms"] / row["onnx_ms"]
                print(f"{name:9s} batch {row['batch']:4d}: JAX {row['jax_ms']:.3f} ms, ONNX "
                      f"{row['onnx_ms']:.3f} ms (JAX / ONNX {ratio:.1f})", flush=True)
        return 0
    if args.what == "learner":
        return _print_learner(args)
    if args.what == "compare":
        configs = {"A": compare_config(parser.prog, args.a),
                   "B": compare_config(parser.prog, args.b)}
        print(f"uavjax compare benchmark: A = [{args.a}], B = [{args.b}] (train.py options, "
              f"learning from the first step), {args.seeds} seeds each; {_machine()}")
        row = bench_compare(configs, args.seeds, args.chunks)
        print(f"A {row['transitions_per_s_A']:,.0f} transitions/s, B "
              f"{row['transitions_per_s_B']:,.0f} (medians of {args.chunks} chunks); B / A "
              f"{row['ratio']:.3f}, B faster in {row['rounds_faster']} of {row['rounds']} "
              f"rounds", flush=True)
        return 0
    if args.what == "matmul":
        from uavjax.agents.networks import native_bfloat16

        native = {True: "yes", False: "no", None: "unknown"}[native_bfloat16()]
        print(f"uavjax matmul benchmark: GFLOP/s of (rows x 512) @ (512 x 512); {_machine()}; "
              f"native bfloat16 arithmetic: {native}")
        for row in bench_matmul(args.rows, args.repeats):
            rates = ", ".join(f"{row[f'gflops_{n}']:.0f} at {n} rows" for n in args.rows)
            print(f"{row['kind']:>20}: {rates}; error {row['rel_error']:.1e}", flush=True)
        return 0
    if args.what == "seeds":
        print(f"uavjax seed-axis benchmark: {args.approach} at the training defaults, "
              f"{args.matmul_dtype} matmuls, scenario 2; {_machine()}")
        cols = ["seeds", "transitions_per_s", "updates_per_s", "vs_one_after_another"]
        print(" | ".join(f"{c:>22}" for c in cols))
        for row in bench_seeds(args.approach, args.seeds, args.chunks, args.matmul_dtype):
            print(" | ".join(f"{row[c]:>22.2f}" if c == "vs_one_after_another"
                             else f"{row[c]:>22,.0f}" for c in cols), flush=True)
        return 0

    print(f"uavjax env benchmark: scenario {args.scenario}, nav task, wind on, lidar 20 beams; "
          f"{_machine()}; {args.steps} control steps x {args.repeats} repeats")
    cols = ["num_envs", "ctrl_steps_per_s", "physics_steps_per_s", "ms_per_ctrl_step",
            "ms_mjx_step", "ms_controller_drag", "ms_lidar", "ms_rest"]
    print(" | ".join(f"{c:>18}" for c in cols))
    for n in args.num_envs:
        row = bench_env(n, args.steps, args.scenario, args.repeats)
        print(" | ".join(f"{row[c]:>18,.0f}" if c.endswith("per_s") or c == "num_envs"
                         else f"{row[c]:>18.2f}" for c in cols), flush=True)
    return 0


def _machine() -> str:
    import jax

    return (f"jax {jax.__version__} on {jax.devices()[0].platform} "
            f"({platform.processor() or platform.machine()})")


def _print_learner(args) -> int:
    print(f"uavjax learner benchmark: scenario 2, nav, wind on, training defaults, "
          f"{args.num_envs} envs, {args.updates_per_step} updates per env step; {_machine()}")
    cols = ["approach", "transitions_per_s", "updates_per_s", "samples_per_s",
            "env_only_transitions_per_s", "update_only_per_s"]
    print(" | ".join(f"{c:>26}" for c in cols))
    rates = {}
    for name in args.approach:
        algo, net = APPROACHES[name]["algo"], APPROACHES[name]["net"]
        flops = update_flops(algo, net)  # float32's count; bfloat16's is 0.2 % above it
        for dtype in args.matmul_dtype:
            row = bench_learner(algo, net, args.num_envs, args.updates_per_step, args.chunks,
                                dtype)
            row["approach"] = f"{name} ({algo}-{net}, {dtype})"
            print(" | ".join(f"{row[c]:>26}" if c == "approach" else f"{row[c]:>26,.0f}"
                             for c in cols), flush=True)
            rates[name, dtype] = (flops, row["update_only_per_s"])
    peaks = {}
    for dtype in args.matmul_dtype:
        peaks[dtype] = small, large = (matmul_peak(256, 512, 512, dtype=dtype),
                                       matmul_peak(2048, 512, 512, dtype=dtype))
        print(f"\n{dtype} matmul peak here (float32 result): {small:.0f} GFLOP/s at "
              f"256x512x512 (one update's shape), {large:.0f} at 2048x512x512")
    for (name, dtype), (flops, per_s) in rates.items():
        gflops = flops * per_s / 1e9
        small, large = peaks[dtype]
        print(f"{name}, {dtype}: {flops / 1e9:.2f} GFLOP per update (XLA), {gflops:.0f} "
              f"GFLOP/s while updating = {gflops / small:.0%} of the 256x512x512 {dtype} "
              f"peak, {gflops / large:.0%} of the large-matmul peak")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
