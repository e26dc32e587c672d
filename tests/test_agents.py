"""Learner pieces without the env: sequence unroll and carry resets, bootstrapping, the
updates of every algorithm x net on synthetic data, config validation."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uavjax.envs as envs
from uavjax.agents.config import (APPROACHES, PRESETS, SCHEDULES, TrainConfig,
                                  approach_config, preset_values)
from uavjax.agents.learner import make_agent, nstep_targets
from uavjax.agents.replay import Transition, make_buffer, unroll
from benchmarks.bench import xla_flops
from uavjax.envs import observation

ENV = envs.make_config(scenario=1, wind=False)
OBS = observation.size(ENV)


def agent_for(algo, net, **kw):
    cfg = approach_config(algo=algo, net=net, mlp_hidden=32, batch_size=24, **kw)
    return make_agent(cfg, ENV)


def sequences(key, batch, length, first=None, terminal=None, carry=None):
    k1, k2, k3, k4 = jax.random.split(key, 4)
    zeros = jnp.zeros((batch, length))
    return Transition(
        obs=jax.random.uniform(k1, (batch, length, OBS), minval=0.0, maxval=5.0),
        action=jax.random.uniform(k2, (batch, length, 3), minval=-1, maxval=1),
        reward=jax.random.choice(k3, jnp.array([0.0, 100.0, -10.0]), (batch, length)),
        terminal=zeros if terminal is None else terminal,
        next_obs=jax.random.uniform(k4, (batch, length, OBS), minval=0.0, maxval=5.0),
        first=zeros if first is None else first,
        carry=carry if carry is not None else (
            jnp.full((batch, length, 32), 0.3), jnp.full((batch, length, 32), -0.2)))


def jit_unroll(agent, burn_in, memoryless=False):
    """`unroll` of the agent's actor, jitted (eager flax ops are slow)."""
    return jax.jit(lambda params, seq: unroll(agent.actor.apply, params, seq, burn_in,
                                              memoryless, True))


def reference_unroll(agent, params, seq, burn_in):
    """Step by step in Python: start from the stored carry, zero it at every `first`."""
    apply = jax.jit(agent.actor.apply)
    outs = []
    for b in range(seq.obs.shape[0]):
        carry = jax.tree.map(lambda c: c[b, 0], seq.carry)
        row = []
        for t in range(seq.obs.shape[1]):
            if seq.first[b, t] > 0:
                carry = agent.initial_carry()
            out, carry = apply(params, seq.obs[b, t], carry)
            row.append(out)
        outs.append(jnp.stack(row)[burn_in:])
    return jnp.stack(outs)


def test_unroll_matches_step_by_step_and_resets_at_episode_start():
    agent = agent_for("td3", "lstm", seq_len=6, burn_in=3)
    params, _ = jax.jit(agent.init)(jax.random.PRNGKey(0))
    first = jnp.zeros((3, 9)).at[0, 5].set(1).at[1, 1].set(1).at[1, 7].set(1)
    seq = sequences(jax.random.PRNGKey(1), 3, 9, first=first)
    run = jit_unroll(agent, burn_in=3)
    out, _ = run(params.actor, seq)
    np.testing.assert_allclose(out, reference_unroll(agent, params.actor, seq, 3), atol=1e-5)

    # Nothing before an episode start leaks past it: change the earlier steps and the
    # stored carry, and the outputs from the start on stay the same.
    other = sequences(jax.random.PRNGKey(2), 3, 9, first=first,
                      carry=(jnp.ones((3, 9, 32)), jnp.ones((3, 9, 32))))
    mixed = seq.replace(obs=seq.obs.at[0, :5].set(other.obs[0, :5]).at[1, :1].set(
        other.obs[1, :1]), carry=other.carry)
    out2, _ = run(params.actor, mixed)
    np.testing.assert_allclose(out2[0, 5 - 3:], out[0, 5 - 3:], atol=1e-6)
    np.testing.assert_allclose(out2[1], out[1], atol=1e-6)
    # ... while a sequence without a start does depend on its stored carry.
    assert not np.allclose(out2[2], out[2], atol=1e-4)


def test_next_output_continues_the_episode_history():
    """The output at next_obs uses the carry after obs, even at an episode's last step."""
    agent = agent_for("td3", "lstm", seq_len=4, burn_in=0)
    params, _ = jax.jit(agent.init)(jax.random.PRNGKey(0))
    first = jnp.zeros((1, 4)).at[0, 2].set(1)
    seq = sequences(jax.random.PRNGKey(3), 1, 4, first=first)
    _, next_out = jit_unroll(agent, burn_in=0)(params.actor, seq)
    carry = jax.tree.map(lambda c: c[0, 0], seq.carry)
    for t in range(2):
        _, carry = agent.actor.apply(params.actor, seq.obs[0, t], carry)
    expected, _ = agent.actor.apply(params.actor, seq.next_obs[0, 1], carry)
    np.testing.assert_allclose(next_out[0, 1], expected, atol=1e-5)


def test_memoryless_lstm_ignores_history():
    agent = agent_for("td3", "lstm", seq_len=1)
    assert agent.config.memoryless and agent.config.burn_in == 0
    params, _ = jax.jit(agent.init)(jax.random.PRNGKey(0))
    seq = sequences(jax.random.PRNGKey(4), 4, 1)
    out, _ = jit_unroll(agent, burn_in=0, memoryless=True)(params.actor, seq)
    zero_carry = agent.initial_carry()
    expected = jnp.stack([agent.actor.apply(params.actor, seq.obs[b, 0], zero_carry)[0]
                          for b in range(4)])
    np.testing.assert_allclose(out[:, 0], expected, atol=1e-5)
    # Acting is memoryless too.
    obs = seq.obs[:, 0]
    a1, _ = agent.act(params.actor, obs, (jnp.ones((4, 32)),) * 2, jax.random.PRNGKey(0), False)
    a2, _ = agent.act(params.actor, obs, agent.initial_carry((4,)), jax.random.PRNGKey(0), False)
    np.testing.assert_allclose(a1, a2, atol=1e-6)


def test_buffer_samples_contiguous_steps_of_one_env():
    """Sampled sequences are consecutive steps of one env (their `first` flags then reset
    the carry): encode (env, time) in the observation and read it back."""
    num_envs, length = 3, 5
    buffer = make_buffer(num_envs, num_envs * 20, 8, length)
    example = jax.tree.map(lambda x: x[0, 0], sequences(jax.random.PRNGKey(0), 1, 1))
    state = buffer.init(example)
    add, sample = jax.jit(buffer.add), jax.jit(buffer.sample)
    for t in range(30):  # wraps around the 20-step ring
        step = jax.tree.map(lambda x: jnp.broadcast_to(x, (num_envs, 1) + x.shape), example)
        obs = jnp.zeros((num_envs, 1, OBS)).at[:, 0, 0].set(jnp.arange(num_envs))
        step = step.replace(obs=obs.at[:, 0, 1].set(t))
        state = add(state, step)
    for k in range(5):
        seq = sample(state, jax.random.PRNGKey(k)).experience
        env_id, time = seq.obs[..., 0], seq.obs[..., 1]
        assert np.all(env_id == env_id[:, :1])
        assert np.all(np.diff(time, axis=1) == 1)
        assert np.all(time >= 10)  # only the 20 newest steps survive


@pytest.mark.parametrize("algo", ["td3", "sac", "ddpg"])
def test_terminal_steps_do_not_bootstrap_truncated_ones_do(algo):
    agent = agent_for(algo, "lstm", seq_len=4, burn_in=2)
    params, _ = jax.jit(agent.init)(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(5)

    @jax.jit
    def loss(seq):
        return agent._critic_loss(params.critic, params, seq, key)[0]

    for terminal, bootstraps in ((1.0, False), (0.0, True)):
        seq = sequences(jax.random.PRNGKey(6), 4, 6, terminal=jnp.full((4, 6), terminal))
        moved = seq.replace(next_obs=seq.next_obs + 3.0)
        assert (abs(float(loss(seq)) - float(loss(moved))) > 1e-6) == bootstraps


def test_nstep_targets_by_hand():
    """Burn-in 1, L = 5, n = 3; step 3 terminates, step 4 is truncated (step 5 starts a new
    episode). Hand-computed: the rewards up to the window's end or the episode's, and the
    bootstrap's discount and position (an index into the steps after the burn-in)."""
    g = 0.9
    seq = Transition(obs=None, action=None, next_obs=None, carry=None,
                     reward=jnp.array([[10.0, 1, 2, 3, 4, 5, 6, 7]]),
                     terminal=jnp.array([[0.0, 0, 0, 1, 0, 0, 0, 0]]),
                     first=jnp.array([[1.0, 0, 0, 0, 0, 1, 0, 0]]))
    ret, discount, offset = nstep_targets(seq, burn_in=1, seq_len=5, n=3, gamma=g)
    np.testing.assert_allclose(ret[0], [1 + 2 * g + 3 * g * g, 2 + 3 * g, 3, 4,
                                        5 + 6 * g + 7 * g * g], rtol=1e-6)
    np.testing.assert_allclose(discount[0], [0, 0, 0, g, g ** 3], rtol=1e-6)
    assert offset[0].tolist()[3:] == [3, 6]  # (the terminal ones bootstrap from nothing)
    one = nstep_targets(seq, burn_in=1, seq_len=5, n=1, gamma=g)  # the one-step target
    np.testing.assert_allclose(one[0][0], [1, 2, 3, 4, 5])
    np.testing.assert_allclose(one[1][0], [g, g, 0, g, g], rtol=1e-6)
    assert one[2][0].tolist() == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("net", ["lstm", "mlp"])
def test_nstep_critic_bootstraps_only_from_the_windows_last_observation(net):
    agent = agent_for("td3", net, n_step=3, **({"seq_len": 4} if net == "lstm" else {}))
    cfg = agent.config
    params, _ = jax.jit(agent.init)(jax.random.PRNGKey(0))
    loss = jax.jit(lambda seq: agent._critic_loss(params.critic, params, seq,
                                                  jax.random.PRNGKey(5))[0])
    seq = sequences(jax.random.PRNGKey(6), 4, cfg.sample_length,
                    carry=None if net == "lstm" else ())
    assert seq.reward.shape[1] == cfg.burn_in + cfg.seq_len + 2
    moved = lambda a, b: seq.replace(next_obs=seq.next_obs.at[:, a:b].add(3.0))  # noqa: E731
    # No episode ends in the window: step i bootstraps from next_obs[i + 2] only.
    after_window = cfg.burn_in + 2
    assert float(loss(moved(cfg.burn_in, after_window))) == float(loss(seq))
    assert float(loss(moved(after_window, None))) != float(loss(seq))


@pytest.mark.parametrize("algo, net, dtype", [  # one per algorithm in the fast tier
    ("td3", "lstm", "float32"), ("sac", "lstm", "float32"), ("ddpg", "mlp", "float32"),
    ("sac", "lstm", "bfloat16"),
    pytest.param("sac", "mlp", "float32", marks=pytest.mark.slow),
    pytest.param("td3", "mlp", "float32", marks=pytest.mark.slow),
    pytest.param("ddpg", "lstm", "float32", marks=pytest.mark.slow),
    pytest.param("td3", "lstm", "bfloat16", marks=pytest.mark.slow),
    pytest.param("ddpg", "mlp", "bfloat16", marks=pytest.mark.slow)])
def test_updates_stay_finite_and_fit_the_critic(algo, net, dtype):
    """300 updates on a fixed batch of synthetic sequences: finite losses and parameters,
    the critic loss falls, the target nets move towards the online ones."""
    agent = agent_for(algo, net, critic_lr=3e-3, matmul_dtype=dtype)
    cfg = agent.config
    params, opt = jax.jit(agent.init)(jax.random.PRNGKey(0))
    nseq = cfg.batch_size // cfg.seq_len
    seq = sequences(jax.random.PRNGKey(7), nseq, cfg.sample_length,
                    terminal=jnp.zeros((nseq, cfg.sample_length)).at[:, -1].set(1.0),
                    carry=None if net == "lstm" else ())

    @jax.jit
    def run(params, opt):
        def body(c, k):
            params, opt, i = c
            params, opt, m = agent.update(params, opt, seq, k, i)
            return (params, opt, i + 1), m
        (params, opt, _), m = jax.lax.scan(body, (params, opt, jnp.int32(0)),
                                           jax.random.split(jax.random.PRNGKey(8), 300))
        return params, m

    new, m = run(params, opt)
    for value in jax.tree.leaves((new, m)):
        assert np.all(np.isfinite(value))
    assert float(m["critic_loss"][-20:].mean()) < 0.5 * float(m["critic_loss"][:20].mean())
    # The target critic trails the online one: 300 updates of tau moved it most of the way
    # from where both started towards where the online critic went.
    gap = lambda a, b: float(sum(jnp.sum(jnp.square(x - y))  # noqa: E731
                                 for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b))))
    assert 0 < gap(new.target_critic, new.critic) < 0.8 * gap(params.critic, new.critic)
    if algo == "sac":
        assert float(m["alpha"][-1]) != pytest.approx(cfg.init_alpha)


def test_td3_actor_loss_computes_q1_alone():
    """TD3's actor loss asks the critic for its first head only: the same Q1 as from both
    heads (layer for layer the same parameters), the same actor gradients, and about half
    the FLOPs of the actor step (the second head's 2 x 512 MLP is not computed)."""
    agent = agent_for("td3", "lstm")
    cfg = agent.config
    params, opt = jax.jit(agent.init)(jax.random.PRNGKey(0))
    nseq = cfg.batch_size // cfg.seq_len
    seq = sequences(jax.random.PRNGKey(3), nseq, cfg.sample_length)
    obs, action = seq.obs[:, 0], seq.action[:, 0]
    both = agent.critic.apply(params.critic, obs, action)
    q1 = agent.critic.apply(params.critic, obs, action, first=1)
    assert both.shape == (nseq, 2) and q1.shape == (nseq, 1)
    np.testing.assert_allclose(q1[:, 0], both[:, 0], rtol=1e-6)

    def both_heads_loss(actor_params):  # what the actor loss was before
        out, _ = agent._unroll(actor_params, seq)
        q = agent.critic.apply(params.critic, agent._train_steps(seq).obs,
                               jnp.tanh(out[:, :cfg.seq_len]))[..., 0]
        return -jnp.mean(q)

    key = jax.random.PRNGKey(4)
    loss, grads = jax.jit(jax.value_and_grad(
        lambda a: agent._actor_loss(a, params, seq, key)[0]))(params.actor)
    ref_loss, ref_grads = jax.jit(jax.value_and_grad(both_heads_loss))(params.actor)
    np.testing.assert_allclose(loss, ref_loss, rtol=1e-6)
    for g, r in zip(jax.tree.leaves(grads), jax.tree.leaves(ref_grads)):
        np.testing.assert_allclose(g, r, rtol=1e-5, atol=1e-7)

    new = xla_flops(jax.grad(lambda a: agent._actor_loss(a, params, seq, key)[0]),
                    params.actor)
    assert new < 0.7 * xla_flops(jax.grad(both_heads_loss), params.actor)


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_saturation_penalty_by_hand(algo):
    """--preact-bound 1: the actor loss gains the batch mean of the squared pre-tanh excess
    beyond +-1, summed over the commands (by hand on fixed outputs; and on an MLP actor's
    outputs scaled up to saturate, against its loss without the option); none otherwise."""
    agent = agent_for(algo, "mlp", preact_bound=1.0)
    out = jnp.array([[2.5, -0.5, -3.0], [0.0, 1.0, 1.25]])
    np.testing.assert_allclose(agent.saturation_penalty(out), (1.5 ** 2 + 2.0 ** 2 + 0.25 ** 2)
                               / 2, rtol=1e-6)
    plain = agent_for(algo, "mlp")
    assert float(plain.saturation_penalty(out)) == 0.0
    params, _ = agent.init(jax.random.PRNGKey(0))
    actor = jax.tree.map(lambda x: 40.0 * x, params.actor)  # outputs well beyond +-1
    seq = sequences(jax.random.PRNGKey(3), agent.config.batch_size, 1)
    key = jax.random.PRNGKey(4)
    loss = agent._actor_loss(actor, params, seq, key)[0]
    base = plain._actor_loss(actor, params, seq, key)[0]
    raw, _ = agent.actor.apply(actor, seq.obs[:, 0], ())
    excess = np.maximum(np.abs(np.asarray(raw)) - 1.0, 0.0)
    assert excess.max() > 1.0
    np.testing.assert_allclose(loss - base, np.mean(np.sum(excess ** 2, axis=-1)), rtol=1e-4)
    with pytest.raises(ValueError, match="preact_bound must be positive"):
        TrainConfig(algo=algo, preact_bound=0.0)


def _bf16(x) -> np.ndarray:
    """x rounded to bfloat16 (to nearest even), back in float64."""
    return np.asarray(jnp.asarray(x, jnp.float32).astype(jnp.bfloat16), np.float64)


def test_mixed_matmul_against_float64():
    """`mixed_matmul` (matmul_dtype="bfloat16"): forward and both backward matmuls are the
    exact products of the bfloat16-rounded operands up to float32 accumulation, against
    float64 numpy; the gradients are float32; all three matmuls take bfloat16 operands
    with a float32 result (the fast kind, BENCHMARKS.md); the seed axis' vmap alike."""
    from uavjax.agents.networks import mixed_matmul

    kx, kw_, kg = jax.random.split(jax.random.PRNGKey(0), 3)
    x = jax.random.normal(kx, (3, 5, 64))
    w = jax.random.normal(kw_, (64, 32))
    g = jax.random.normal(kg, (3, 5, 32))  # the cotangent of the output
    y, vjp = jax.vjp(mixed_matmul, x, w)
    dx, dw = vjp(g)
    xb, wb, gb = _bf16(x), _bf16(w), _bf16(g)
    for got, want in [(y, xb @ wb), (dx, gb @ wb.T),
                      (dw, np.einsum("btk,btn->kn", xb, gb))]:
        assert got.dtype == jnp.float32
        np.testing.assert_allclose(np.asarray(got, np.float64), want, rtol=1e-5,
                                   atol=1e-5 * np.abs(want).max())
    # bfloat16 rounding is visible: the float32 product differs by more than float32 error.
    assert np.abs(np.asarray(y, np.float64) - np.asarray(x, np.float64)
                  @ np.asarray(w, np.float64)).max() > 1e-3
    jaxpr = jax.make_jaxpr(lambda x, w, g: jax.vjp(mixed_matmul, x, w)[1](g))(x, w, g)
    dots = [e for e in jaxpr.jaxpr.eqns if e.primitive.name == "dot_general"]
    assert len(dots) == 3 and all(  # forward, dx, dw
        [v.aval.dtype for v in e.invars] == [jnp.bfloat16] * 2
        and e.outvars[0].aval.dtype == jnp.float32 for e in dots)
    ys = jax.vmap(mixed_matmul)(jnp.stack([x, -x]), jnp.stack([w, 2 * w]))
    np.testing.assert_allclose(ys[1], -2 * y, rtol=1e-6, atol=1e-6)


def test_bfloat16_matmuls_keep_the_parameters_and_the_values():
    """matmul_dtype changes how the MLP layers multiply, not what they hold: the same
    float32 parameter tree (a checkpoint restores into either), Q values and actions within
    bfloat16's rounding of the float32 ones."""
    obs = jax.random.uniform(jax.random.PRNGKey(1), (16, OBS), maxval=5.0)
    action = jax.random.uniform(jax.random.PRNGKey(2), (16, 3), minval=-1)
    for algo, net in [("sac", "lstm"), ("ddpg", "mlp")]:
        f32, b16 = (approach_config(algo=algo, net=net, matmul_dtype=d)
                    for d in ("float32", "bfloat16"))
        a32, a16 = make_agent(f32, ENV), make_agent(b16, ENV)
        params, _ = jax.jit(a32.init)(jax.random.PRNGKey(0))
        p16, _ = jax.jit(a16.init)(jax.random.PRNGKey(0))
        assert jax.tree.structure(params) == jax.tree.structure(p16)
        for x, y in zip(jax.tree.leaves(params), jax.tree.leaves(p16)):
            assert x.dtype == y.dtype and np.array_equal(x, y)
        q32, q16 = (np.asarray(a.critic.apply(params.critic, obs, action)) for a in (a32, a16))
        assert q16.dtype == np.float32
        np.testing.assert_allclose(q16, q32, rtol=0, atol=0.02 * np.abs(q32).max())
        assert not np.array_equal(q16, q32)
        carry = a32.initial_carry((16,))
        act32, act16 = (np.asarray(a.act(params.actor, obs, carry, jax.random.PRNGKey(3),
                                         explore=False)[0]) for a in (a32, a16))
        np.testing.assert_allclose(act16, act32, atol=0.02)


# /proc/cpuinfo excerpts: this project's Intel Xeon (AVX-512-BF16, AMX), an AVX2 AMD EPYC,
# an Arm Neoverse with and without BF16.
XEON = "processor\t: 0\nflags\t\t: fpu sse avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n"
EPYC = "processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse fma avx avx2\n"
ARM_BF16 = "processor\t: 0\nFeatures\t: fp asimd sve bf16 i8mm\n"
ARM = "processor\t: 0\nFeatures\t: fp asimd crc32\n"


def test_native_bfloat16_reads_the_cpu_flags():
    from uavjax.agents.networks import bfloat16_warning, native_bfloat16

    assert [native_bfloat16(t) for t in (XEON, EPYC, ARM_BF16, ARM, "", "model name: x")
            ] == [True, False, True, False, None, None]
    warning = bfloat16_warning("bfloat16", "cpu", EPYC)
    assert "no native bfloat16" in warning and "\n" not in warning
    # Only bfloat16 on a CPU that is known to lack it warns.
    assert bfloat16_warning("bfloat16", "cpu", XEON) is None
    assert bfloat16_warning("bfloat16", "cpu", "") is None
    assert bfloat16_warning("bfloat16", "gpu", EPYC) is None
    assert bfloat16_warning("float32", "cpu", EPYC) is None


@pytest.mark.parametrize("kw, message", [
    (dict(algo="ppo"), "unknown algorithm"),
    (dict(matmul_dtype="float16"), "unknown matmul dtype"),
    (dict(net="gru"), "unknown network"),
    (dict(net="mlp", seq_len=8), "--seq-len and --burn-in apply to the lstm"),
    (dict(net="mlp"), "an mlp replays single transitions"),
    (dict(seq_len=3, batch_size=256), "multiple of seq_len"),
    (dict(seq_len=1, burn_in=2), "burn_in needs seq_len > 1"),
    (dict(num_envs=64, buffer_size=256), "holds fewer than"),
    (dict(gamma=1.0), "gamma must be in"),
    (dict(total_steps=0), "total_steps must be a positive integer"),
    (dict(n_step=0), "n_step must be a positive integer"),
])
def test_config_rejects_bad_values(kw, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**kw)


def test_config_defaults_follow_the_paper():
    td3 = TrainConfig(algo="td3")
    assert (td3.net, td3.seq_len, td3.burn_in, td3.lstm_size) == ("lstm", 8, 4, 32)
    assert (td3.gamma, td3.batch_size, td3.actor_lr, td3.policy_delay) == (0.99, 256, 3e-4, 2)
    assert (td3.policy_noise, td3.noise_clip, TrainConfig().target_entropy) == (0.2, 0.5, -3.0)
    ddpg = approach_config(algo="ddpg")
    assert (ddpg.net, ddpg.seq_len, ddpg.burn_in) == ("mlp", 1, 0)
    agent = make_agent(ddpg, ENV)
    assert agent.critic.heads == 1 and agent.critic.hidden == (512,) * 3
    assert agent.actor.hidden == (512,) * 3
    sac = make_agent(approach_config(algo="sac"), ENV)
    assert sac.critic.heads == 2 and sac.critic.hidden == (512, 512) and sac.actor.out == 6
    assert dataclasses.asdict(TrainConfig.from_json(td3.to_json())) == dataclasses.asdict(td3)


@pytest.mark.parametrize("algo, net, approach, tau, critic_lr", [
    ("sac", "lstm", "3DDC-S", 0.02, 1e-3), ("sac", "mlp", "3DNDRL-S", 0.005, 3e-4),
    ("td3", "lstm", "3DDC-D", 0.02, 1e-3), ("td3", "mlp", None, 0.005, 3e-4),
    ("ddpg", "mlp", "3DNDRL-D", 0.005, 3e-4), ("ddpg", "lstm", None, 0.005, 3e-4),
])
def test_each_approach_is_its_preset(algo, net, approach, tau, critic_lr):
    """An approach's config is its preset (APPROACHES) on the field defaults, whether named
    or picked by algo and net; a pair without a paper name gets the field defaults and its
    net's replay settings; a given value wins over the preset, the approach's algo and net
    do not change, and a config keeps its values through its JSON."""
    cfg = approach_config(algo=algo, net=net)
    assert (cfg.algo, cfg.net, cfg.tau, cfg.critic_lr) == (algo, net, tau, critic_lr)
    assert (cfg.seq_len, cfg.burn_in) == ((8, 4) if net == "lstm" else (1, 0))
    if approach is not None:
        assert approach_config(approach) == cfg
        assert approach_config(approach, tau=0.1).tau == 0.1
        with pytest.raises(ValueError, match=f"{approach} is {algo}"):
            approach_config(approach, algo="td3" if algo != "td3" else "sac")
    given = approach_config(algo=algo, net=net, tau=0.1, critic_lr=5e-4)
    assert (given.tau, given.critic_lr) == (0.1, 5e-4)
    paper = approach_config(algo=algo, net=net, preset_name="paper")  # the paper's values
    assert paper == TrainConfig(algo=algo, net=net, seq_len=cfg.seq_len, burn_in=cfg.burn_in)
    assert TrainConfig.from_json(cfg.to_json()) == cfg
    with pytest.raises(ValueError, match="tau must be in"):
        approach_config(algo=algo, net=net, tau=0.0)


def test_preset_values_list_what_each_preset_changes():
    """--help and docs/options.md show each preset's own values beside the defaults."""
    mlp = {"3DNDRL-D": 1, "3DNDRL-S": 1}
    lstm = dict.fromkeys(("3DDC-D", "3DDC-S"))
    randomised = {f: {"--preset randomised": v} for f, v in PRESETS["randomised"]["env"].items()}
    assert preset_values() == {
        "seq_len": mlp, "burn_in": dict.fromkeys(mlp, 0), "tau": dict.fromkeys(lstm, 0.02),
        "critic_lr": dict.fromkeys(lstm, 1e-3), "preact_bound": {"3DDC-D": 2.0},
        "schedule": {"3DDC-D": SCHEDULES["near-first"]}, "mlp_hidden": {"--preset small": 64},
        **randomised}  # the env fields of a preset by their own names
    small = approach_config("3DDC-S", preset_name="small")
    assert small == approach_config("3DDC-S", mlp_hidden=64)
    assert set(APPROACHES) == {"3DDC-D", "3DDC-S", "3DNDRL-D", "3DNDRL-S"}
    with pytest.raises(ValueError, match="unknown approach 'PPO'"):
        approach_config("PPO")
    with pytest.raises(ValueError, match="unknown preset 'fast'"):
        approach_config("3DDC-D", preset_name="fast")


def test_a_run_of_an_earlier_version_reads_unless_it_used_a_removed_option():
    """Fields since removed read at their neutral value and are refused otherwise."""
    data = TrainConfig().to_json() | {"her_ratio": 0.0, "her_horizon": 100,
                                      "expl_noise_corr": 0.0, "critic_layer_norm": False}
    assert TrainConfig.from_json(data) == TrainConfig()
    with pytest.raises(ValueError, match="trained with her_ratio=0.5, an option this uavjax"):
        TrainConfig.from_json(data | {"her_ratio": 0.5})


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_exploration_noise_is_spread_over_the_envs_when_asked(algo):
    """--expl-noise-max: env i of 4 explores at 0.1 + 0.1 i (0.1 ... 0.4); without it every
    env at --expl-noise. Measured as the std of explored minus deterministic actions over
    4 000 draws (tanh outputs near 0, so the [-1, 1] clip seldom acts)."""
    obs = jnp.zeros((4, OBS))
    for kw, want in (({}, [0.1] * 4), ({"expl_noise_max": 0.4}, [0.1, 0.2, 0.3, 0.4])):
        agent = agent_for(algo, "mlp", **kw)
        params, _ = agent.init(jax.random.PRNGKey(0))
        act = jax.jit(jax.vmap(lambda k: agent.act(params.actor, obs, None, k, True)[0]))
        mode = agent.act(params.actor, obs, None, jax.random.PRNGKey(0), False)[0]
        assert float(jnp.abs(mode).max()) < 0.3
        noise = act(jax.random.split(jax.random.PRNGKey(1), 4000)) - mode
        np.testing.assert_allclose(np.asarray(noise.std(axis=(0, 2))), want, rtol=0.06)
    with pytest.raises(ValueError, match="expl_noise_max .* must be at least"):
        TrainConfig(algo=algo, expl_noise_max=0.05)
