"""Every hyper-parameter of training in one validated, JSON-serialisable config tree.

`TrainConfig` holds the run's `EnvConfig` in `env`; `train.py` exposes every field of both
as `--field-name` (uavjax.cli), with the help text declared here. The paper's approaches
are named presets of this tree (`APPROACHES`, `approach_config`). Counts of steps are
transitions (env steps summed over the parallel envs), as in brax.
"""

from __future__ import annotations

import dataclasses
import math

from uavjax.configtree import from_dict, option, to_dict
from uavjax.envs.config import EnvConfig

ALGOS = ("td3", "sac", "ddpg")
NETS = ("lstm", "mlp")
MATMUL_DTYPES = ("float32", "bfloat16")

# The paper's approaches as presets of the tree: paper name -> TrainConfig fields.
APPROACHES = {
    "3DDC-D": {"algo": "td3", "net": "lstm"},
    "3DDC-S": {"algo": "sac", "net": "lstm"},
    "3DNDRL-D": {"algo": "ddpg", "net": "mlp"},
    "3DNDRL-S": {"algo": "sac", "net": "mlp"},
}
# The paper's training sweep (`train.py --paper`): transitions per approach and scenario,
# navigation task, wind on, chosen from the measured curves of RESULTS.md (each a little
# past where its evaluation first held >= 90 %; docs/design.md, "The paper's sweep").
# 3DDC-D in scenario 1: 1 M, since two of three seeds were still rising at 600 000.
PAPER_BUDGETS = {
    ("3DDC-D", 1): 1_000_000, ("3DDC-S", 1): 600_000,
    ("3DNDRL-D", 1): 600_000, ("3DNDRL-S", 1): 600_000,
    ("3DDC-D", 2): 2_000_000, ("3DDC-S", 2): 1_500_000,
    ("3DNDRL-D", 2): 1_000_000, ("3DNDRL-S", 2): 1_000_000,
}
_f = option  # short, for the many fields below


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Training configuration; `resolve()` fills the defaults that depend on algo and net."""

    algo: str = _f("td3", "td3 (3DDC-D), sac (3DDC-S / 3DNDRL-S) or ddpg (3DNDRL-D)",
                   choices=ALGOS)
    net: str | None = _f(None, "actor network; default lstm (td3, sac), mlp (ddpg)",
                         choices=NETS)
    seq_len: int | None = _f(None, "replayed sequence length L (lstm; 1 = the authors' "
                             "memoryless LSTM: td3, scenario 2, 90 % at a median of 907 k "
                             "transitions over 3 seeds, 8 at 1.61 M on one; RESULTS.md); "
                             "default 8 for lstm, 1 for mlp")
    burn_in: int | None = _f(None, "steps before each sequence that only warm the LSTM state; "
                             "default 4 for lstm with L > 1, else 0")

    n_step: int = _f(1, "n-step returns: each target sums up to n rewards before it "
                     "bootstraps (1 = the one-step target of TD3/SAC/DDPG; 3 measured "
                     "slower for 3DDC-D in scenario 2, RESULTS.md)")

    her_ratio: float = _f(0.0, "hindsight relabelling (HER's future strategy, "
                          "uavjax.agents.her): the fraction of replayed sequences whose "
                          "target becomes a position the drone reached later in the same "
                          "episode; 0 = off (nav task with one target per episode; 0.5 "
                          "measured slower for 3DDC-S in scenario 2, RESULTS.md)")
    her_horizon: int = _f(100, "hindsight relabelling: the relabelled target is reached at "
                          "most this many steps after a sequence's last step")

    env: EnvConfig = _f(EnvConfig(), "the environment trained in")
    curriculum_steps: int = _f(0, "a curriculum of target distance: the first this many "
                               "transitions are trained with the navigation targets drawn "
                               "within --curriculum-xy-range (x and y) instead of "
                               "--target-xy-range, the rest with the env as given (the "
                               "evaluation always flies the env as given); 0 = none")
    curriculum_xy_range: float = _f(2.0, "curriculum: the x-y target range (m) of its first "
                                    "--curriculum-steps transitions")

    # Sizes.
    seed: int = _f(0, "seed of everything (same seed, same numbers on CPU)")
    total_steps: int = _f(3_000_000, "transitions to collect")
    num_envs: int = _f(64, "parallel envs (256 with --updates-per-step 8 measured no faster "
                       "to 90 %: sac, scenario 2, one seed; RESULTS.md)")
    chunk_steps: int = _f(25, "vectorised env steps per jitted call (progress bar period)")
    updates_per_step: int = _f(4, "gradient updates per vectorised env step")
    batch_size: int = _f(256, "transitions per gradient update (sequences x L)")
    buffer_size: int = _f(500_000, "replay capacity in transitions")
    learning_starts: int = _f(10_000, "transitions of uniform random actions before learning")

    # Optimisation (authors' code: Adam 3e-4, batch 256, gamma 0.99).
    actor_lr: float = _f(3e-4, "Adam learning rate of the actor")
    critic_lr: float | None = _f(None, "Adam learning rate of the critic; default 1e-3 for "
                                 "sac with the lstm actor (3DDC-S: 90 % sooner than at 3e-4 "
                                 "on 4 of 6 seeds, later on 1; RESULTS.md), else 3e-4")
    gamma: float = _f(0.99, "discount")
    tau: float | None = _f(None, "target network step size (optax.incremental_update); "
                           "default 0.02 for sac with the lstm actor (3DDC-S: 504 k transitions "
                           "to 90 % against 705 k at 0.005, 3 seeds), else 0.005 (td3 at "
                           "0.02 measured slower)")
    policy_delay: int = _f(2, "td3: critic updates per actor and target update")
    policy_noise: float = _f(0.2, "td3: target policy smoothing noise std")
    noise_clip: float = _f(0.5, "td3: target policy smoothing clip")
    expl_noise: float = _f(0.1, "td3/ddpg: Gaussian exploration noise std")
    expl_noise_max: float | None = _f(None, "td3/ddpg: explore each env at its own noise "
                                      "std, spread evenly over the envs from --expl-noise "
                                      "to this (FastTD3's mixed noise scales, fixed per env); "
                                      "default: every env at --expl-noise")
    expl_noise_corr: float = _f(0.0, "td3/ddpg: correlation of each env's exploration noise "
                                "from one control step to the next (an AR(1), i.e. discrete "
                                "Ornstein-Uhlenbeck, process whose stationary std is the "
                                "Gaussian's); default 0: independent draws, as TD3")
    preact_bound: float | None = _f(None, "td3/ddpg: add to the actor loss the mean square of "
                                    "its pre-tanh outputs beyond +-this, so that no command "
                                    "stays saturated where tanh's gradient vanishes (a stuck "
                                    "3DDC-D seed held its forward command at -1, hovering); "
                                    "default: no penalty, as TD3")
    alpha_lr: float = _f(3e-4, "sac: learning rate of the entropy temperature")
    init_alpha: float = _f(0.1, "sac: initial entropy temperature")
    target_entropy: float = _f(-3.0, "sac: target entropy")

    # Networks.
    lstm_size: int = _f(32, "LSTM cells of the lstm actor")
    mlp_hidden: int = _f(512, "width of the MLP layers (actor 3 layers; critic 2 beside an "
                         "lstm actor, 3 beside an mlp one)")
    critic_layer_norm: bool = _f(False, "LayerNorm after each hidden layer of the critics "
                                 "(before the ReLU, as in BRO's critics; measured 1.25 times "
                                 "slower to 90 %: sac, scenario 2, one seed; RESULTS.md)")
    matmul_dtype: str = _f("float32", "operands of the MLP layers' matmuls: bfloat16 = "
                           "bfloat16 operands, float32 accumulation, results, parameters "
                           "and gradients (about 3 times faster matmuls on a CPU with "
                           "AVX-512-BF16/AMX; BENCHMARKS.md)", choices=MATMUL_DTYPES)

    # Fine-tuning.
    init_from: str | None = _f(None, "fine-tune: start from the networks, target networks and "
                               "optimiser states of this run's latest checkpoint (its algo, "
                               "net and widths unless given; fresh envs and replay buffer, "
                               "step 0)")

    # Evaluation and logging.
    eval_every: int = _f(100_000, "transitions between evaluations, logs and checkpoints")
    eval_episodes: int = _f(64, "deterministic evaluation episodes (a fixed seeded set)")
    keep_checkpoints: bool = _f(False, "keep every checkpoint, not only the last two (all but "
                                "the latest without the replay buffer, about 4 MB each at "
                                "the defaults): to choose one later on a validation set "
                                "(eval.py --choose, then --step N)")

    def resolve(self) -> "TrainConfig":
        """Fill algo/net-dependent defaults and validate; one-line ValueError on bad values."""
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algorithm {self.algo!r}: choose one of {ALGOS}")
        net = self.net or ("mlp" if self.algo == "ddpg" else "lstm")
        if net not in NETS:
            raise ValueError(f"unknown network {net!r}: choose one of {NETS}")
        seq_len = self.seq_len if self.seq_len is not None else (8 if net == "lstm" else 1)
        if net == "mlp" and seq_len != 1:
            raise ValueError("--seq-len applies to the lstm actor; an mlp replays single "
                             "transitions")
        burn_in = self.burn_in
        if burn_in is None:
            burn_in = 4 if net == "lstm" and seq_len > 1 else 0
        if not isinstance(self.env, EnvConfig):
            raise ValueError(f"env must be an EnvConfig, got {type(self.env).__name__}")
        # 3DDC-S's measured defaults (RESULTS.md): tau from "A faster target critic for
        # 3DDC-S", critic_lr from "Hindsight relabelling, ... and a faster critic for 3DDC-S"
        sac_lstm = self.algo == "sac" and net == "lstm"
        tau = self.tau if self.tau is not None else (0.02 if sac_lstm else 0.005)
        critic_lr = self.critic_lr if self.critic_lr is not None else (
            1e-3 if sac_lstm else 3e-4)
        cfg = dataclasses.replace(self, net=net, seq_len=seq_len, burn_in=burn_in, tau=tau,
                                  critic_lr=critic_lr)
        cfg._validate()
        return cfg

    @property
    def memoryless(self) -> bool:
        """An LSTM fed one step at a time from a zero state (the authors' use)."""
        return self.net == "lstm" and self.seq_len == 1

    @property
    def sample_length(self) -> int:
        """Steps per replayed sequence: burn-in + L + (n_step - 1), the last ones only for
        the n-step targets."""
        return self.burn_in + self.seq_len + self.n_step - 1

    @property
    def correlated_noise(self) -> bool:
        """Whether acting keeps an exploration-noise state per env (td3/ddpg with
        `expl_noise_corr` > 0; the TrainingState's `noise`)."""
        return self.algo != "sac" and self.expl_noise_corr > 0

    @property
    def relabels(self) -> bool:
        """Whether replayed sequences are hindsight-relabelled (uavjax.agents.her)."""
        return self.her_ratio > 0

    @property
    def buffer_length(self) -> int:
        """Steps per sequence read from the buffer: `sample_length`, and `her_horizon` more
        for hindsight relabelling."""
        return self.sample_length + (self.her_horizon if self.relabels else 0)

    @property
    def curriculum(self) -> "TrainConfig | None":
        """The config of the curriculum's first stage (its env's targets within
        `curriculum_xy_range`), or None without a curriculum."""
        if not self.curriculum_steps:
            return None
        env = dataclasses.replace(self.env, target_xy_range=self.curriculum_xy_range)
        return dataclasses.replace(self, env=env, curriculum_steps=0)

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
        positive = ("total_steps", "num_envs", "chunk_steps", "batch_size", "buffer_size",
                    "policy_delay", "lstm_size", "mlp_hidden", "eval_every", "eval_episodes",
                    "seq_len", "n_step", "her_horizon")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        for name in ("updates_per_step", "learning_starts", "burn_in", "curriculum_steps"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
        for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha", "curriculum_xy_range"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0 <= self.gamma < 1:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma!r}")
        if not 0 < self.tau <= 1:
            raise ValueError(f"tau must be in (0, 1], got {self.tau!r}")
        for name in ("policy_noise", "noise_clip", "expl_noise"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)!r}")
        if self.expl_noise_max is not None and not self.expl_noise_max >= self.expl_noise:
            raise ValueError(f"expl_noise_max ({self.expl_noise_max!r}) must be at least "
                             f"expl_noise ({self.expl_noise!r})")
        if self.preact_bound is not None and not self.preact_bound > 0:
            raise ValueError(f"preact_bound must be positive, got {self.preact_bound!r}")
        if not 0 <= self.expl_noise_corr < 1:
            raise ValueError(f"expl_noise_corr must be in [0, 1), got {self.expl_noise_corr!r}")
        if self.matmul_dtype not in MATMUL_DTYPES:
            raise ValueError(f"unknown matmul dtype {self.matmul_dtype!r}: choose one of "
                             f"{MATMUL_DTYPES}")
        if self.batch_size % self.seq_len:
            raise ValueError(f"batch_size ({self.batch_size}) must be a multiple of seq_len "
                             f"({self.seq_len})")
        if self.memoryless and self.burn_in:
            raise ValueError("burn_in needs seq_len > 1 (seq_len 1 is the memoryless LSTM)")
        if not 0 <= self.her_ratio <= 1:
            raise ValueError(f"her_ratio must be in [0, 1], got {self.her_ratio!r}")
        if self.relabels:
            env = self.env
            if env.task != "nav" or env.nav_targets != 1:
                raise ValueError("hindsight relabelling (her_ratio > 0) needs the nav task "
                                 "with one target per episode")
            if env.arrival_reward in (0.0, env.collision_reward):
                raise ValueError("hindsight relabelling needs an arrival reward that is "
                                 "neither 0 nor the collision reward")
        if self.buffer_size // self.num_envs < self.buffer_length + 1:
            raise ValueError(f"buffer_size ({self.buffer_size}) holds fewer than "
                             f"{self.buffer_length + 1} steps per env at {self.num_envs} envs")

    def to_json(self) -> dict:
        return to_dict(self)

    @staticmethod
    def from_json(data: dict) -> "TrainConfig":
        """The config of a run's JSON (also the flat layout of runs before the tree)."""
        data = dict(data)
        if "env" not in data:  # runs written before EnvConfig was nested here
            env = dict(data.pop("env_overrides", {}))
            for name in ("scenario", "task", "wind", "episode_length"):
                if name in data:
                    env[name] = data.pop(name)
            data["env"] = env
        return from_dict(TrainConfig, data).resolve()


def approach_config(name: str, **fields) -> TrainConfig:
    """The preset of a paper approach (`APPROACHES`), with `fields` on top."""
    if name not in APPROACHES:
        raise ValueError(f"unknown approach {name!r}: choose one of {', '.join(APPROACHES)}")
    return TrainConfig(**(APPROACHES[name] | fields))


def approach_of(config: TrainConfig) -> str:
    """The paper name of a resolved config's (algo, net), else "algo-net"."""
    for name, preset in APPROACHES.items():
        if preset == {"algo": config.algo, "net": config.net}:
            return name
    return f"{config.algo}-{config.net}"
