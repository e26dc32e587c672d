"""Hindsight relabelling (uavjax.agents.her): a hand-computed sequence, the goal drawn only
from the same episode, and the poses a training run stores reproducing its observations."""

import jax
import jax.numpy as jnp
import numpy as np

from stub_env import CONFIG, TINY_HER, StubEnv
from uavjax.agents import her
from uavjax.agents.replay import Transition
from uavjax.training import make_trainer

ENV = CONFIG  # arrival_radius 0.5, arrival reward 100, collision reward -10


def line_sequence(first, terminal, reward, window=6, step=0.3):
    """One sequence flying +x at `step` m per control period at z = 1, heading +y (yaw
    pi/2); pose t = position before step t and after it."""
    x = step * jnp.arange(window + 1.0)
    pos = jnp.stack([x, jnp.zeros_like(x), jnp.ones_like(x)], -1)
    yaw = jnp.full((window + 1, 1), jnp.pi / 2)
    pose = jnp.concatenate([pos[:-1], yaw[:-1], pos[1:], yaw[1:]], -1)
    obs = jnp.arange(window * 10.0).reshape(window, 10)  # 4 beams, 3 command, 3 target
    return Transition(obs=obs, action=jnp.zeros((window, 3)), reward=jnp.asarray(reward),
                      terminal=jnp.asarray(terminal), next_obs=obs + 1000.0,
                      first=jnp.asarray(first), carry=(), pose=pose)


def relabel_one(seq, later_first, later_pose, ratio=1.0, key=0):
    batch = jax.tree.map(lambda x: x[None], seq)
    k_goal, k_which = jax.random.split(jax.random.PRNGKey(key))
    out = her.relabel(batch, later_first[None], later_pose[None], k_goal, k_which, ratio, ENV)
    return jax.tree.map(lambda x: np.asarray(x[0]), out)


def test_relabelling_a_sequence_against_a_hand_computed_case():
    """An episode that collides at step 1, then one that starts at step 2 and flies on past
    the window; with no later steps the goal is where the window's last step ends, x = 1.8.
    Steps 2..5 are relabelled: arrival (within 0.5 m) after steps 4 (x = 1.5) and 5 (1.8),
    a new relabelled episode at 5; steps 0 and 1 (the earlier episode) keep their labels."""
    seq = line_sequence(first=[1.0, 0, 1, 0, 0, 0], terminal=[0.0, 1, 0, 0, 0, 0],
                        reward=[0.0, -10, 0, 0, 0, 0])
    out = relabel_one(seq, jnp.zeros((0,)), jnp.zeros((0, 8)))
    np.testing.assert_array_equal(out.reward, [0, -10, 0, 0, 100, 100])
    np.testing.assert_array_equal(out.terminal, [0, 1, 0, 0, 1, 1])
    np.testing.assert_array_equal(out.first, [1, 0, 1, 0, 0, 1])
    # Target entries: the goal 1.8 - x m ahead along +x, seen from a vehicle facing +y:
    # heading -pi/2 (on its right), elevation 0.
    x = 0.3 * np.arange(7)
    for t in range(2, 6):
        np.testing.assert_allclose(out.obs[t, -3:], [-np.pi / 2, 0, 1.8 - x[t]], atol=1e-6)
        np.testing.assert_allclose(out.obs[t, :-3], np.asarray(seq.obs)[t, :-3])
    np.testing.assert_allclose(out.next_obs[4, -3:], [-np.pi / 2, 0, 0.3], atol=1e-6)
    np.testing.assert_allclose(out.next_obs[5, -1], 0.0, atol=1e-6)
    for name in ("obs", "next_obs"):  # the earlier episode is untouched
        np.testing.assert_array_equal(getattr(out, name)[:2], np.asarray(getattr(seq, name))[:2])
    # ratio 0 relabels nothing.
    none = relabel_one(seq, jnp.zeros((0,)), jnp.zeros((0, 8)), ratio=0.0)
    for a, b in zip(jax.tree.leaves(none), jax.tree.leaves(seq)):
        np.testing.assert_array_equal(a, b)


def test_a_collision_keeps_its_label_and_a_relabelled_arrival_ends_the_episode():
    """The window's episode collides at its last step (x = 1.8), which is then the only goal
    there is: step 4 (ending at x = 1.5) arrives, step 5 starts a relabelled episode and
    keeps its -10 and termination, its next_obs untouched."""
    seq = line_sequence(first=[0.0] * 6, terminal=[0.0, 0, 0, 0, 0, 1],
                        reward=[0.0, 0, 0, 0, 0, -10])
    later = jnp.full((3, 8), 50.0)  # another episode's poses: never a goal
    out = relabel_one(seq, jnp.array([1.0, 0, 0]), later)
    np.testing.assert_array_equal(out.reward, [0, 0, 0, 0, 100, -10])
    np.testing.assert_array_equal(out.terminal, [0, 0, 0, 0, 1, 1])
    np.testing.assert_array_equal(out.first, [0, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(out.next_obs[5], np.asarray(seq.next_obs)[5])
    np.testing.assert_allclose(out.obs[0, -1], 1.8, atol=1e-6)


def test_the_goal_is_a_position_reached_later_in_the_same_episode():
    """Later steps 0 and 1 continue the window's episode, step 2 starts another: the goal is
    the end of the window's last step or of later step 0 or 1, each of them drawn."""
    seq = line_sequence(first=[0.0] * 6, terminal=[0.0] * 6, reward=[0.0] * 6)
    ends = jnp.array([[5.0, 5, 1], [7, 7, 1], [9, 9, 1], [11, 11, 1]])
    later = jnp.concatenate([jnp.zeros((4, 4)), ends, jnp.zeros((4, 1))], -1)
    seen = set()
    for key in range(60):
        out = relabel_one(seq, jnp.array([0.0, 0, 1, 0]), later, key=key)
        h, e, d = out.obs[0, -3:]
        a = h + np.pi / 2
        goal = np.array([0.0, 0, 1]) + d * np.array(
            [np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        seen.add(tuple(np.round(goal, 4) + 0.0))
    assert seen == {(1.8, 0.0, 1.0), (5.0, 5.0, 1.0), (7.0, 7.0, 1.0)}


def test_a_run_stores_the_poses_of_its_observations():
    """In a training run (the stub env), every stored observation's target entries put the
    target at one place throughout its episode, at `obs` and at `next_obs` alike (also at
    the last step before an auto-reset), given the stored poses; and poses chain."""
    cfg = TINY_HER.resolve()
    trainer = make_trainer(cfg, StubEnv(cfg.env))
    ts = trainer.init(0)
    for _ in range(3):
        ts, _ = trainer.chunk(ts)
    buf = jax.tree.map(lambda x: np.asarray(x[0]), ts.buffer)
    n = int(buf.current_index)
    exp = jax.tree.map(lambda x: x[:, :n], buf.experience)

    def target(pose, obs):
        h, e, d = obs[..., -3], obs[..., -2], obs[..., -1]
        a = h + pose[..., 3]
        return pose[..., :3] + d[..., None] * np.stack(
            [np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1)

    at_obs, at_next = target(exp.pose[..., :4], exp.obs), target(exp.pose[..., 4:], exp.next_obs)
    np.testing.assert_allclose(at_obs, at_next, atol=1e-4)
    same = exp.first[:, 1:] == 0
    assert same.sum() > 100 and (~same).sum() > 4  # episodes and resets both present
    np.testing.assert_allclose(at_obs[:, 1:][same], at_obs[:, :-1][same], atol=1e-4)
    np.testing.assert_array_equal(exp.pose[:, 1:, :4][same], exp.pose[:, :-1, 4:][same])
    # A relabelled batch from this buffer: every target is one reached in the buffer.
    seq = her.sample(jax.tree.map(lambda x: x[0], ts.buffer), jax.random.PRNGKey(0), 16,
                     cfg.sample_length, 8, 1.0, cfg.env)
    goals = target(np.asarray(seq.pose[:, -1, :4]), np.asarray(seq.obs[:, -1]))
    reached = exp.pose[..., 4:7].reshape(-1, 3)
    assert all(np.min(np.linalg.norm(reached - g, axis=1)) < 1e-4 for g in goals)
