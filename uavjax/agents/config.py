"""Every hyper-parameter of training in one validated, JSON-serialisable config tree.

`TrainConfig` holds the run's `EnvConfig` in `env`; `train.py` exposes every field of both
as `--field-name` (uavjax.cli), with the help text declared here, but the settings of an
evaluation (`option(train=False)`), which eval.py offers. The paper's approaches
are named presets of this tree (`APPROACHES`, `approach_config`). Counts of steps are
transitions (env steps summed over the parallel envs), as in brax.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from uavjax.configtree import from_dict, option, to_dict
from uavjax.envs.config import REMOVED_FIELDS as REMOVED_ENV_FIELDS
from uavjax.envs.config import EnvConfig
from uavjax.errors import UsageError

ALGOS = ("td3", "sac", "ddpg")
NETS = ("lstm", "mlp")
MATMUL_DTYPES = ("float32", "bfloat16")

# The network's own replay settings: an LSTM actor replays sequences with a burn-in, an MLP
# single transitions. Every preset starts from these.
NET_PRESETS = {"lstm": {"seq_len": 8, "burn_in": 4}, "mlp": {"seq_len": 1, "burn_in": 0}}
# The actor network of an algorithm when none is given (the paper's pairings).
DEFAULT_NET = {"td3": "lstm", "sac": "lstm", "ddpg": "mlp"}
# The paper's training sweep (`train.py --paper`): transitions per approach and scenario,
# navigation task, wind on (docs/design.md, "The paper's sweep").
PAPER_BUDGETS = {
    ("3DDC-D", 1): 1_000_000, ("3DDC-S", 1): 600_000,
    ("3DNDRL-D", 1): 600_000, ("3DNDRL-S", 1): 600_000,
    ("3DDC-D", 2): 2_000_000, ("3DDC-S", 2): 1_500_000,
    ("3DNDRL-D", 2): 1_000_000, ("3DNDRL-S", 2): 1_000_000,
}
# Fields of earlier uavjax versions, and the value at which a run of theirs trained as this
# version does (from_json drops them there and refuses a run that used them otherwise).
# ANY: the field was moot at every value.
ANY = object()
REMOVED_FIELDS = {"her_ratio": 0.0, "her_horizon": ANY, "expl_noise_corr": 0.0,
                  "critic_layer_norm": False, "curriculum_steps": 0,
                  "curriculum_xy_range": ANY}
# ... and of a schedule's stages.
REMOVED_STAGE_FIELDS = {"blocked_targets": None, "expl_noise_max": None}
_f = option  # short, for the many fields below


@dataclasses.dataclass(frozen=True)
class Stage:
    """A stage of a training schedule (`TrainConfig.schedule`): from `start` transitions on
    (to the next stage's start, the last to the run's end), training runs with these changes;
    a field left unset keeps the config's own value. Evaluations fly the config's env."""

    start: int = _f(0, "transitions at which the stage begins")
    target_xy_range: float | None = _f(None, "the env's target_xy_range in this stage")
    fresh_buffer: bool = _f(False, "start the stage with an empty replay buffer")
    warmup: int = _f(0, "transitions of uniform random actions from the stage's start on, "
                     "before learning goes on")

    def __post_init__(self):
        for name in ("start", "warmup"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise UsageError(f"a stage's {name} must be a non-negative integer, got "
                                 f"{value!r}")


# Named schedules (train.py --schedule NAME); a run's config.json holds the stages themselves.
SCHEDULES: dict[str, tuple[Stage, ...]] = {
    "none": (),
    # Targets within 2 m in x and y first; then the task as given, from an empty buffer
    # refilled by random actions.
    "near-first": (Stage(0, target_xy_range=2.0),
                   Stage(134_400, fresh_buffer=True, warmup=10_000)),
}


# The paper's approaches as named presets of the tree: paper name -> TrainConfig fields (on
# top of NET_PRESETS and the field defaults, which are the paper's hyper-parameters), with
# the best settings found for the recurrent double critics (docs/experiments/).
# `approach_config` applies them; train.py's --algo/--net pick the preset of that pair, and
# its --help lists them.
APPROACHES = {
    "3DDC-D": {"algo": "td3", "net": "lstm", "tau": 0.02, "critic_lr": 1e-3,
               "preact_bound": 2.0, "schedule": SCHEDULES["near-first"]},
    "3DDC-S": {"algo": "sac", "net": "lstm", "tau": 0.02, "critic_lr": 1e-3},
    "3DNDRL-D": {"algo": "ddpg", "net": "mlp"},
    "3DNDRL-S": {"algo": "sac", "net": "mlp"},
}
# Named presets on top of an approach's (train.py --preset NAME; approach_config's
# preset_name): "paper" keeps only the approach's algorithm and network, the paper's
# hyper-parameters (the field defaults); "small" makes the networks 64 wide (the LSTM
# stays 32), for a quick demo on a laptop; "randomised" trains on a vehicle and sensors
# drawn anew at every reset (uavjax.envs.dynamics, uavjax.envs.faults), for a real drone.
# A preset's "env" entries go on top of the env's defaults, the options' on top of them.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "small": {"mlp_hidden": 64},
    "randomised": {"env": {
        "mass_scale": (0.7, 1.3), "inertia_scale": (0.8, 1.2), "com_offset": 0.01,
        "motor_scale": (0.8, 1.0), "rotor_tau": (0.0, 0.03), "drag_scale": (0.8, 1.2),
        "vel_gain_scale": (0.8, 1.2), "latency": (0, 4), "wind_sigma_scale": (0.5, 1.5),
        "lidar_noise_std": 0.05, "beam_dropout": 0.1, "velocity_noise_std": 0.02}},
}


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Training configuration, validated when made (a bad value is a one-line ValueError).
    The field defaults are the paper's hyper-parameters for td3 with an LSTM actor;
    `approach_config` builds the config of an approach from its preset (APPROACHES)."""

    algo: str = _f("td3", "learning algorithm: td3, sac or ddpg", choices=ALGOS)
    net: str = _f("lstm", "actor network: lstm (an LSTM whose state runs through each "
                  "episode) or mlp", choices=NETS)
    seq_len: int = _f(8, "length L of the replayed sequences an lstm actor learns on (1: "
                      "the authors' memoryless LSTM, fed one step from a zero state); 1 for "
                      "an mlp")
    burn_in: int = _f(4, "steps before each replayed sequence that only warm the LSTM "
                      "state (no loss on them); 0 for an mlp, and unless given for seq_len 1")
    n_step: int = _f(1, "n-step returns: each critic target sums up to n rewards before it "
                     "bootstraps (1: the one-step target of TD3, SAC and DDPG)")

    env: EnvConfig = _f(EnvConfig(), "the environment trained in")
    schedule: tuple[Stage, ...] = _f((), "a schedule of the training task: stages that "
                                     "change the env's targets and the replay buffer from "
                                     "given transitions on (uavjax.agents.config.SCHEDULES); "
                                     "the evaluations fly the env as given", names=SCHEDULES)

    # Sizes.
    seed: int = _f(0, "seed of everything (same seed, same numbers on one CPU)")
    total_steps: int = _f(3_000_000, "transitions to collect (env steps summed over the "
                          "parallel envs)")
    num_envs: int = _f(64, "parallel envs")
    chunk_steps: int = _f(25, "vectorised env steps per jitted call (the progress bar's "
                          "period)")
    updates_per_step: int = _f(4, "gradient updates per vectorised env step")
    batch_size: int = _f(256, "transitions per gradient update (sequences x L)")
    buffer_size: int = _f(500_000, "replay capacity in transitions")
    learning_starts: int = _f(10_000, "transitions of uniform random actions before "
                              "learning starts")

    # Optimisation.
    actor_lr: float = _f(3e-4, "Adam learning rate of the actor")
    critic_lr: float = _f(3e-4, "Adam learning rate of the critics")
    gamma: float = _f(0.99, "discount")
    tau: float = _f(0.005, "target network step size (optax.incremental_update)")
    policy_delay: int = _f(2, "td3: critic updates per actor and target update")
    policy_noise: float = _f(0.2, "td3: std of the target policy smoothing noise")
    noise_clip: float = _f(0.5, "td3: clip of the target policy smoothing noise")
    expl_noise: float = _f(0.1, "td3/ddpg: std of the Gaussian exploration noise")
    expl_noise_max: float | None = _f(None, "td3/ddpg: FastTD3's mixed exploration noise: "
                                      "env i of N explores at its own std, spread evenly "
                                      "from --expl-noise to this (fixed per env); none: "
                                      "every env at --expl-noise")
    preact_bound: float | None = _f(None, "td3/ddpg: add to the actor loss the mean square "
                                    "of its pre-tanh outputs beyond +-this, so that no "
                                    "command stays saturated where tanh's gradient "
                                    "vanishes; none: no penalty")
    alpha_lr: float = _f(3e-4, "sac: learning rate of the entropy temperature")
    init_alpha: float = _f(0.1, "sac: initial entropy temperature")
    target_entropy: float = _f(-3.0, "sac: target entropy of the automatic temperature")

    # Networks.
    lstm_size: int = _f(32, "LSTM cells of the lstm actor")
    mlp_hidden: int = _f(512, "width of the MLP layers (actor: 3 layers; critic: 2 beside "
                         "an lstm actor, 3 beside an mlp one)")
    matmul_dtype: str = _f("float32", "operands of the MLP layers' matmuls: bfloat16 "
                           "rounds them to bfloat16 and accumulates, returns and trains in "
                           "float32 (faster only on a CPU with native bfloat16: "
                           "AVX-512-BF16, AMX)", choices=MATMUL_DTYPES)

    # Fine-tuning.
    init_from: str | None = _f(None, "fine-tune: start from the networks, target networks "
                               "and optimiser states of this run's latest checkpoint (its "
                               "algo, net and widths unless given; fresh envs and replay "
                               "buffer, step 0), or from the actor of the shipped agent of "
                               "this name (python -m uavjax.zoo list; fresh critics)")

    # Evaluation and logging.
    eval_every: int = _f(33_600, "transitions between evaluations, logs and checkpoints")
    eval_episodes: int = _f(64, "deterministic evaluation episodes (a fixed seeded set)")
    stop_success: float | None = _f(0.9, "end each seed's run once its periodic evaluation "
                                    "has reached this success --stop-evals times in a row "
                                    "(its checkpoint of that step is its last; a group's "
                                    "other seeds go on); none: train to --total-steps")
    stop_evals: int = _f(2, "evaluations in a row at --stop-success that end a run")
    keep_checkpoints: bool = _f(False, "keep every checkpoint, not only the last two (all "
                                "but the latest without the replay buffer): to choose one "
                                "later on a validation set (eval.py --choose, then --step)")

    def __post_init__(self):
        self._validate()

    @property
    def memoryless(self) -> bool:
        """An LSTM fed one step at a time from a zero state (the authors' use)."""
        return self.net == "lstm" and self.seq_len == 1

    @property
    def sample_length(self) -> int:
        """Steps per replayed sequence: burn-in + L + (n_step - 1), the last ones only for
        the n-step targets."""
        return self.burn_in + self.seq_len + self.n_step - 1

    def stage_at(self, step: int) -> int | None:
        """The index of the schedule's stage that the chunk starting at transition `step`
        trains in (None before the first stage, and without a schedule)."""
        started = [i for i, stage in enumerate(self.schedule) if stage.start <= step]
        return started[-1] if started else None

    def stage_config(self, index: int | None) -> "TrainConfig":
        """The config that the chunks of stage `index` train with: the stage's targets, and
        learning from the end of its warm-up (the config itself, without its schedule, for
        None)."""
        if index is None:
            return dataclasses.replace(self, schedule=())
        stage = self.schedule[index]
        env = self.env
        if stage.target_xy_range is not None:
            env = dataclasses.replace(env, target_xy_range=stage.target_xy_range)
        fields = {"env": env, "schedule": ()}
        if stage.warmup:
            fields["learning_starts"] = max(self.learning_starts, stage.start + stage.warmup)
        return dataclasses.replace(self, **fields)

    @property
    def steps_per_chunk(self) -> int:
        return self.num_envs * self.chunk_steps

    @property
    def num_chunks(self) -> int:
        return max(1, math.ceil(self.total_steps / self.steps_per_chunk))

    @property
    def chunks_per_eval(self) -> int:
        return max(1, math.ceil(self.eval_every / self.steps_per_chunk))

    def _validate(self) -> None:
        if self.algo not in ALGOS:
            raise UsageError(f"unknown algorithm {self.algo!r}: choose one of {ALGOS}")
        if self.net not in NETS:
            raise UsageError(f"unknown network {self.net!r}: choose one of {NETS}")
        if not isinstance(self.env, EnvConfig):
            raise UsageError(f"env must be an EnvConfig, got {type(self.env).__name__}")
        positive = ("total_steps", "num_envs", "chunk_steps", "batch_size", "buffer_size",
                    "policy_delay", "lstm_size", "mlp_hidden", "eval_every", "eval_episodes",
                    "seq_len", "n_step", "stop_evals")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise UsageError(f"{name} must be a positive integer, got {value!r}")
        for name in ("updates_per_step", "learning_starts", "burn_in"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise UsageError(f"{name} must be a non-negative integer, got {value!r}")
        for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha"):
            if not getattr(self, name) > 0:
                raise UsageError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0 <= self.gamma < 1:
            raise UsageError(f"gamma must be in [0, 1), got {self.gamma!r}")
        if not 0 < self.tau <= 1:
            raise UsageError(f"tau must be in (0, 1], got {self.tau!r}")
        for name in ("policy_noise", "noise_clip", "expl_noise"):
            if not getattr(self, name) >= 0:
                raise UsageError(f"{name} must be non-negative, got {getattr(self, name)!r}")
        if self.expl_noise_max is not None and not self.expl_noise_max >= self.expl_noise:
            raise UsageError(f"expl_noise_max ({self.expl_noise_max!r}) must be at least "
                             f"expl_noise ({self.expl_noise!r})")
        if self.stop_success is not None and not 0 < self.stop_success <= 1:
            raise UsageError(f"stop_success must be in (0, 1], got {self.stop_success!r}")
        if self.preact_bound is not None and not self.preact_bound > 0:
            raise UsageError(f"preact_bound must be positive, got {self.preact_bound!r}")
        if self.matmul_dtype not in MATMUL_DTYPES:
            raise UsageError(f"unknown matmul dtype {self.matmul_dtype!r}: choose one of "
                             f"{MATMUL_DTYPES}")
        if self.net == "mlp" and (self.seq_len, self.burn_in) != (1, 0):
            raise UsageError("--seq-len and --burn-in apply to the lstm actor; an mlp "
                             "replays single transitions (seq_len 1, burn_in 0)")
        if self.batch_size % self.seq_len:
            raise UsageError(f"batch_size ({self.batch_size}) must be a multiple of seq_len "
                             f"({self.seq_len})")
        if self.memoryless and self.burn_in:
            raise UsageError("burn_in needs seq_len > 1 (seq_len 1 is the memoryless LSTM)")
        if self.buffer_size // self.num_envs < self.sample_length + 1:
            raise UsageError(f"buffer_size ({self.buffer_size}) holds fewer than "
                             f"{self.sample_length + 1} steps per env at {self.num_envs} envs")
        if not isinstance(self.schedule, tuple) or not all(
                isinstance(stage, Stage) for stage in self.schedule):
            raise UsageError("schedule must be a tuple of Stage")
        starts = [stage.start for stage in self.schedule]
        if starts != sorted(set(starts)):
            raise UsageError(f"a schedule's stages must start at increasing steps, got "
                             f"{starts}")
        for i in range(len(self.schedule)):  # each stage's env valid
            self.stage_config(i)

    def to_json(self) -> dict:
        return to_dict(self)

    @staticmethod
    def from_json(data: dict) -> "TrainConfig":
        """The config of a run's JSON (also of runs of earlier uavjax versions: the flat
        layout before the tree, fields since removed at the value that changes nothing)."""
        data = dict(data)
        if "env" not in data:  # runs written before EnvConfig was nested here
            env = dict(data.pop("env_overrides", {}))
            for name in ("scenario", "task", "wind", "episode_length"):
                if name in data:
                    env[name] = data.pop(name)
            data["env"] = env
        _drop_removed(data, REMOVED_FIELDS)
        if isinstance(data.get("env"), dict):
            data["env"] = _drop_removed(dict(data["env"]), REMOVED_ENV_FIELDS)
        if isinstance(data.get("schedule"), list):
            data["schedule"] = [_drop_removed(dict(stage), REMOVED_STAGE_FIELDS)
                                if isinstance(stage, dict) else stage
                                for stage in data["schedule"]]
        for name in ("net", "seq_len", "burn_in", "tau", "critic_lr"):  # resolved since
            if data.get(name, 0) is None:
                raise UsageError(f"config field {name} is null (an unresolved config)")
        return from_dict(TrainConfig, data)


def _drop_removed(data: dict, removed: dict[str, Any]) -> dict:
    """`data` without the `removed` fields (name -> the value at which dropping it changes
    nothing, or ANY); a field at another value is a one-line UsageError."""
    for name, neutral in removed.items():
        if name in data:
            value = data.pop(name)
            if neutral is not ANY and value != neutral:
                raise UsageError(f"the run was trained with {name}={value!r}, an option "
                                 "this uavjax no longer has")
    return data


def preset(approach: str | None = None, algo: str | None = None, net: str | None = None,
           name: str | None = None) -> tuple[str | None, dict]:
    """(paper name or None, the preset's fields): of `approach`, or else of the approach of
    (`algo`, `net`) (net default: DEFAULT_NET), on top of the net's NET_PRESETS; with a
    named preset `name` (PRESETS) on top of that, where "paper" keeps only the approach's
    algorithm and network (the paper's hyper-parameters: the field defaults). A pair
    without a paper approach (td3 with an mlp, say) gets only its algo, net and
    NET_PRESETS."""
    if name is not None and name not in PRESETS:
        raise UsageError(f"unknown preset {name!r}: choose one of {', '.join(PRESETS)}")
    if approach is not None:
        if approach not in APPROACHES:
            raise UsageError(f"unknown approach {approach!r}: choose one of "
                             f"{', '.join(APPROACHES)}")
        fields = APPROACHES[approach]
    else:
        algo = algo or TrainConfig.algo
        if algo not in ALGOS:
            raise UsageError(f"unknown algorithm {algo!r}: choose one of {ALGOS}")
        net = net or DEFAULT_NET[algo]
        approach = next((a for a, p in APPROACHES.items()
                         if (p["algo"], p["net"]) == (algo, net)), None)
        fields = APPROACHES[approach] if approach else {"algo": algo, "net": net}
    if fields["net"] not in NETS:
        raise UsageError(f"unknown network {fields['net']!r}: choose one of {NETS}")
    if name == "paper":
        fields = {"algo": fields["algo"], "net": fields["net"]}
    elif name is not None:
        fields = fields | PRESETS[name]
    return approach, NET_PRESETS[fields["net"]] | fields


def approach_config(approach: str | None = None, /, preset_name: str | None = None,
                    **fields) -> TrainConfig:
    """The config of a paper approach (`APPROACHES`), or of the approach that `fields`'
    algo and net name: its preset (with the named preset `preset_name` on top, PRESETS),
    with `fields` on top (`env` an EnvConfig or a dict of its fields; seq_len 1 without a
    burn_in: no burn-in). Where `approach` is given, `algo` and `net` must agree with it."""
    _, values = preset(approach, fields.get("algo"), fields.get("net"), preset_name)
    if fields.get("seq_len") == 1 and "burn_in" not in fields:  # the memoryless LSTM
        values["burn_in"] = 0
    for name in ("algo", "net"):
        if approach is not None and name in fields and fields[name] != values[name]:
            raise UsageError(f"{approach} is {values['algo']} with an {values['net']} actor, "
                             f"not {name} {fields[name]!r}")
    merged = values | fields
    if "env" in values and "env" in fields:  # the options' env fields on the preset's
        env = fields["env"]
        merged["env"] = values["env"] | (to_dict(env) if dataclasses.is_dataclass(env)
                                         else env)
    return from_dict(TrainConfig, merged)


def preset_values() -> dict[str, dict[str, Any]]:
    """{field: {preset: value}} of the fields that an approach's preset sets to other than
    the field's default, and of those a named preset sets (for --help and
    docs/options.md)."""
    defaults = TrainConfig()
    out: dict[str, dict[str, Any]] = {}
    for approach in APPROACHES:
        for field, value in preset(approach)[1].items():
            if field not in ("algo", "net") and value != getattr(defaults, field):
                out.setdefault(field, {})[approach] = value
    for name, fields in PRESETS.items():
        for field, value in fields.items():
            for f, v in (value.items() if field == "env" else [(field, value)]):
                out.setdefault(f, {})[f"--preset {name}"] = v
    return out


def approach_of(config: TrainConfig) -> str:
    """The paper name of a config's (algo, net), else "algo-net"."""
    for name, p in APPROACHES.items():
        if (p["algo"], p["net"]) == (config.algo, config.net):
            return name
    return f"{config.algo}-{config.net}"
