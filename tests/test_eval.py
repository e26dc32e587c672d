"""eval.py and the paper's protocol: metrics, per-trial files and figures, run discovery,
the tables and bad input (fast, in the stub env or before any rollout); single evaluations
of BUG2 and a checkpoint on paired trials and the --paper sweep in the real env (slow;
scenario 1, 8 trials)."""

import csv
import dataclasses
import json
import re
import threading
from pathlib import Path

import jax
import numpy as np
import pytest

import eval as eval_py
from stub_env import CONFIG as STUB
from stub_env import StubEnv
from uavjax import checkpoint, eval_modes, plot, protocol, report
from uavjax.policy import load_policy
from uavjax.agents.config import TrainConfig, approach_config
from uavjax.agents.learner import make_agent
from uavjax.envs.config import EnvConfig

TRIALS = ["--scenario", "1", "--trials", "8"]


def fake_run(run_dir, step=1600, env=None, key=0, **overrides):
    """A run directory with an untrained actor's checkpoint (the plumbing, not the skill)."""
    if not isinstance(env, EnvConfig):
        env = EnvConfig(**{"scenario": 1, **(env or {})})
    cfg = approach_config(**{"algo": "td3", "mlp_hidden": 32, "env": env, **overrides})
    agent = make_agent(cfg)
    params, _ = agent.init(jax.random.PRNGKey(key))
    checkpoint.save(run_dir, step, {"unused": np.zeros(1)}, params.actor, cfg)
    checkpoint.write_config_json(run_dir, cfg)
    return run_dir


def test_a_random_world_run_is_evaluated_in_worlds_training_never_drew(tmp_path, monkeypatch):
    run = fake_run(tmp_path / "run", env={"scenario": "random"})
    made, real = [], eval_modes.make_env

    class Made(Exception):
        pass

    def make_env(fields):  # the env the evaluation would fly, then no rollout
        made.append(real(fields).config)
        raise Made

    monkeypatch.setattr(eval_modes, "make_env", make_env)
    for env_fields in ({}, {"scenario": "random"}):
        with pytest.raises(Made):
            eval_modes.single(run, env_fields, eval_modes.Options(out=tmp_path / "out"))
    assert [(c.scenario, c.held_out_worlds) for c in made] == [("random", True)] * 2


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_a_recorded_rollout_keeps_each_episodes_path_until_its_end():
    """make_rollout(record=True) in the stub (a point that moves by its action): while an
    episode flies, its path moves by the policy's action of each step (t / 100 forward,
    episode i climbing at (i + 1) / 5), and it is NaN after the episode's end (the ceiling,
    reached at a step of its own)."""
    import jax.numpy as jnp

    from uavjax import evaluation

    env = StubEnv(STUB)

    climb = (np.arange(5) + 1) / 5

    def policy(params, state, t):  # the carry counts the steps
        return jnp.stack([t / 100, 0 * t, jnp.asarray(climb, jnp.float32)], -1), t + 1

    rollout = jax.jit(evaluation.make_rollout(env, policy, lambda shape: jnp.zeros(shape),
                                              num_episodes=5, max_steps=60, record=True))
    s = jax.device_get(rollout(None, jax.random.PRNGKey(0)))
    assert s.path.shape == (61, 5, 3)
    assert np.all(s.steps < 60) and len(set(s.steps.tolist())) > 1  # ended apart
    for i, n in enumerate(s.steps):
        t = np.arange(n)
        actions = np.stack([t / 100, 0 * t, climb[i] + 0 * t], -1)
        assert np.isnan(s.path[n + 1:, i]).all() and not np.isnan(s.path[:n + 1, i]).any()
        step = np.diff(s.path[:n + 1, i], axis=0)
        np.testing.assert_allclose(step, actions * STUB.max_speed * STUB.ctrl_dt * 4,
                                   rtol=1e-4, atol=1e-6)


def test_a_flight_stepped_from_python_is_the_rollouts_program_and_stops_when_all_ended():
    """evaluation.Flight (the env's programs shared by every policy, stepped from Python)
    gives make_rollout's stats leaf for leaf, the paths included, for two policies on one
    compiled env, and steps no further than the last episode's end."""
    import jax.numpy as jnp

    from uavjax import evaluation

    env = StubEnv(STUB)
    climb = (np.arange(5) + 1) / 5

    def policy(params, state, t):
        return jnp.stack([t / 100, 0 * t, params * jnp.asarray(climb, jnp.float32)], -1), t + 1

    calls = []
    act = jax.jit(policy)

    def counted(params, state, t):
        calls.append(1)
        return act(params, state, t)

    init = lambda shape: jnp.zeros(shape)  # noqa: E731
    rollout = jax.jit(evaluation.make_rollout(env, policy, init, num_episodes=5, max_steps=60,
                                              record=True))
    flight = evaluation.Flight(env, 5, max_steps=60, record=True)
    for params in (1.0, 1.5):
        key = jax.random.PRNGKey(3)
        want = jax.device_get(rollout(jnp.float32(params), key))
        calls.clear()
        got = jax.device_get(flight.fly(counted, init, jnp.float32(params), key))
        for x, y in zip(jax.tree.leaves(want), jax.tree.leaves(got)):
            np.testing.assert_array_equal(x, y)
        assert len(calls) == want.steps.max() < 60  # not on to the time limit


def test_wilson_intervals_by_hand_and_where_rounding_would_cross_the_rate(tmp_path):
    """The figure of success by obstacle count: Wilson intervals by hand (5 of 10: 0.2366 to
    0.7634; 7 of 7: from 7 / (7 + 1.96^2)), and bounds that hold the rate where the formula
    rounds past it (6 of 6, 0 of 11: matplotlib refused the negative error bar)."""
    low, high = plot.wilson_interval(np.array([0.5, 1.0, 1.0, 0.0]), np.array([10, 7, 6, 11]))
    np.testing.assert_allclose(low[:2], [0.23659, 7 / (7 + 1.96 ** 2)], atol=1e-5)
    np.testing.assert_allclose(high[0], 0.76341, atol=1e-5)
    assert high[1] == high[2] == 1.0 and low[3] == 0.0
    m = {"success": 0.9, "success_by_obstacles": {0: 1.0, 1: 0.0, 2: 0.5},
         "trials_by_obstacles": {0: 6, 1: 11, 2: 10}}
    r = protocol.Result(protocol.BUG2, "random", "nav", True, 27, 777, None, None, m, None,
                        1.0, 0.2, 1)
    assert plot.plot_obstacle_success([r], tmp_path / "o.png").stat().st_size > 0


@pytest.mark.parametrize("stack", [True, False])
def test_the_seeds_of_an_approach_fly_together_as_each_alone(tmp_path, stack):
    """evaluate_all flies policies of one kind (three seeds' actors) with one program, in
    one call when stacked: each policy's trials are those it flies alone (in the same
    mode: a vmapped program rounds otherwise than the unbatched one), returned in the
    entries' order, and a policy of another kind (other widths) between them apart."""
    runs = [fake_run(tmp_path / f"s{k}", env=STUB, key=k, seed=k) for k in range(3)]
    runs.insert(1, fake_run(tmp_path / "wide", env=STUB, key=5, seed=5, mlp_hidden=48))
    entries = [(load_policy(r), r) for r in runs]
    env = StubEnv()
    together = protocol.evaluate_all(env, 8, 0, entries, stack)
    assert [r.train_seed for r in together] == [0, 5, 1, 2]
    for r, (policy, run) in zip(together, entries):
        alone = protocol.evaluate_all(env, 8, 0, [(policy, run)], stack)[0]
        assert r.run_dir == str(run)
        assert protocol.finite(r.metrics) == protocol.finite(alone.metrics)
        for x, y in zip(jax.tree.leaves(r.stats), jax.tree.leaves(alone.stats)):
            np.testing.assert_array_equal(x, y)
    assert not np.array_equal(together[0].stats.path, together[2].stats.path)


def test_programs_compiled_ahead_are_each_settings_own(tmp_path):
    """compile_ahead over two settings (time limits of 20 and 30 steps), then evaluate_all
    of each: each setting flies its own env's programs (each path as long as its own
    limit; the programs compile in a thread after the loop that asked for them)."""
    policy = load_policy(fake_run(tmp_path / "run", env=STUB))
    envs = [StubEnv(dataclasses.replace(STUB, episode_length=n)) for n in (20, 30)]
    entries = [(policy, tmp_path / "run")]
    gate = threading.Event()  # the compiles start once compile_ahead has returned
    protocol.compile_ahead([], stack=False)  # makes the thread
    protocol._POOL.submit(gate.wait)
    protocol.compile_ahead([(env, 6, entries) for env in envs], stack=False)
    gate.set()
    for env in envs:
        for r in protocol.evaluate_all(env, 6, 0, entries, stack=False):
            assert r.stats.path.shape == (env.episode_length + 1, 6, 3)


def test_protocol_metrics_files_and_figure_agree_trial_by_trial(tmp_path):
    run = fake_run(tmp_path / "run", env=STUB)
    policy = load_policy(run)
    env = StubEnv()
    r = protocol.evaluate(env, 8, 0, policy, run)
    assert (r.approach, r.checkpoint_step, r.trials, r.seed) == ("3DDC-D", 1600, 8, 0)
    rows = read_csv(protocol.write_trials(r, tmp_path / "t.csv", env.dt))
    time = np.array([float(x["time_s"]) for x in rows])
    m = r.metrics
    assert len(rows) == 8 and np.isclose(time.mean(), m["time_all"], atol=0.01)
    assert np.isclose(time.std(), m["time_all_std"], atol=0.01)
    outcomes = [(int(x["success"]), int(x["collision"]), int(x["timeout"])) for x in rows]
    assert all(sum(o) == 1 for o in outcomes)  # exactly one outcome per trial
    assert m["n_success"] + m["n_collision"] + m["n_timeout"] == 8
    assert m["success"] == m["n_success"] / 8
    again = protocol.evaluate(env, 8, 0, policy, run)
    np.testing.assert_array_equal(again.stats.target, r.stats.target)  # a seeded set
    other = protocol.evaluate(env, 8, 1, policy, run)
    assert not np.allclose(other.stats.target, r.stats.target)
    summary = json.loads(protocol.write_json([r], tmp_path / "r.json").read_text())[0]
    assert summary["metrics"]["n_success"] == m["n_success"] and summary["run_dir"] == str(run)
    fig = plot.trajectory_figure([("a", r.stats), ("b", r.stats)], env.config)
    top_views = [ax for ax in fig.axes if ax.name == "rectilinear"]
    assert len(top_views) == 2
    # One path per trial (drawn before the arena), each from the start.
    paths = top_views[0].get_lines()[:8]
    for line in paths:
        assert np.allclose([line.get_xdata()[0], line.get_ydata()[0]], STUB.start[:2])
    plot.save(fig, tmp_path / "f.png")


def test_run_discovery_takes_the_papers_env_and_the_longest_run(tmp_path):
    runs = tmp_path / "runs"
    fake_run(runs / "short", step=1600)
    fake_run(runs / "long", step=3200)  # of two 3DDC-D runs, the one trained longest
    fake_run(runs / "calm", step=9600, env={"wind": False})  # not the paper's protocol
    fake_run(runs / "s2", step=800, env={"scenario": 2}, algo="sac")
    (runs / "junk").mkdir()
    (runs / "junk" / "config.json").write_text("{}")  # no checkpoint: ignored
    fake_run(runs / "group" / "seed1", step=800, seed=1)  # a group's run, another seed
    assert protocol.find_runs(runs) == {("3DDC-D", 1): [runs / "long", runs / "group" / "seed1"],
                                        ("3DDC-S", 2): [runs / "s2"]}


@pytest.mark.slow
def test_bug2_reaches_every_target_in_the_empty_arena_in_wind(tmp_path, capsys):
    assert eval_py.main(["--approach", "bug2", *TRIALS, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^success +100 % \(8/8\)$", out, re.M), out
    summary = json.loads((tmp_path / "3DBUG2-s1-nav-seed0.json").read_text())[0]
    assert summary["approach"] == "3DBUG2" and summary["wind"] and summary["trials"] == 8
    m = summary["metrics"]
    assert m["success"] == 1.0 and m["n_collision"] == 0 and m["n_timeout"] == 0
    rows = read_csv(tmp_path / "3DBUG2-s1-nav-seed0.csv")
    assert len(rows) == 8 and all(r["success"] == "1" for r in rows)
    times = np.array([float(r["time_s"]) for r in rows])
    assert np.isclose(times.mean(), m["time_all"]) and np.isclose(times.std(), m["time_all_std"])
    assert (tmp_path / "3DBUG2-s1-nav-seed0.png").is_file()


@pytest.mark.slow
def test_a_checkpoint_flies_the_same_trials_as_bug2(tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    assert eval_py.main(["--run-dir", str(run), *TRIALS, "--no-figure"]) == 0
    assert "3DDC-D (" in capsys.readouterr().out
    ours = read_csv(run / "eval" / "3DDC-D-s1-nav-seed0.csv")
    eval_py.main(["--approach", "bug2", *TRIALS, "--out", str(tmp_path / "b"), "--no-figure"])
    theirs = read_csv(tmp_path / "b" / "3DBUG2-s1-nav-seed0.csv")
    for a, b in zip(ours, theirs):  # paired: the same seeded targets for both
        assert [a[k] for k in ("target_x", "target_y", "target_z")] == \
               [b[k] for k in ("target_x", "target_y", "target_z")]
    assert len({r["target_x"] for r in ours}) == 8
    # Another seed, another set of trials.
    eval_py.main(["--run-dir", str(run), *TRIALS, "--seed", "1", "--no-figure"])
    other = read_csv(run / "eval" / "3DDC-D-s1-nav-seed1.csv")
    assert other[0]["target_x"] != ours[0]["target_x"]


@pytest.mark.slow
def test_paper_sweep_writes_tables_beside_the_papers_numbers(tmp_path, capsys, monkeypatch):
    runs = tmp_path / "runs"
    fake_run(runs / "short", step=1600)
    fake_run(runs / "long", step=3200)  # of two 3DDC-D runs, the one trained longest
    monkeypatch.chdir(tmp_path)  # the default output: runs/paper
    assert eval_py.main(["--paper", "--scenarios", "1", "--tasks", "nav", "--trials", "8"]) == 0
    out = runs / "paper"
    tables = (out / "tables.md").read_text()
    assert "Table 1: navigation task" in tables and "Table 2" not in tables
    rows = {line.split(" | ")[1]: line for line in tables.splitlines()
            if line.startswith("| 1 |")}
    assert list(rows) == list(protocol.ORDER)
    assert "not trained" in rows["3DDC-S"] and "not trained" in rows["3DNDRL-D"]
    bug2_row = rows["3DBUG2"].split(" | ")
    assert bug2_row[2:6] == ["1", "100 [100, 100]", "100 %", "ties"]
    assert "21.92 ± 1.34" in rows["3DBUG2"]
    assert "`long` (3200)" in rows["3DDC-D"]
    results = json.loads((out / "results.json").read_text())
    assert [r["approach"] for r in results["runs"]] == ["3DDC-D", "3DBUG2"]
    assert [(c["approach"], c["seeds"]) for c in results["cells"]] == [("3DDC-D", 1),
                                                                       ("3DBUG2", 1)]
    assert (out / "trials" / "3DBUG2-s1-nav.csv").is_file()
    assert (out / "trials" / "3DDC-D-s1-nav-seed0.csv").is_file()
    assert (out / "trajectories-s1-nav.png").is_file()
    assert "no run found, skipped" in capsys.readouterr().out
    # A second sweep into the same folder is refused (nothing overwritten) unless asked.
    with pytest.raises(SystemExit) as refused:
        eval_py.main(["--paper", "--scenarios", "1", "--tasks", "nav", "--trials", "8"])
    assert refused.value.code == 2 and "pass --overwrite" in capsys.readouterr().err
    # --overwrite replaces the whole sweep: no trial file of the earlier one stays beside it.
    (out / "trials" / "3DDC-D-s1-nav.csv").write_text("an earlier one-seed sweep's trials\n")
    with pytest.raises(SystemExit) as refused:  # a sweep refused on its input removes nothing
        eval_py.main(["--paper", "--run-dir", str(tmp_path), "--overwrite"])  # not a run
    err = capsys.readouterr().err
    assert refused.value.code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert (out / "trials" / "3DDC-D-s1-nav.csv").is_file()
    assert eval_py.main(["--paper", "--scenarios", "1", "--tasks", "nav", "--trials", "8",
                         "--overwrite", "--no-figure"]) == 0
    assert sorted(p.name for p in (out / "trials").iterdir()) == [
        "3DBUG2-s1-nav.csv", "3DDC-D-s1-nav-seed0.csv"]
    assert not (out / "trajectories-s1-nav.png").exists()  # --no-figure: none, not the old


def test_waypoint_verdicts_compare_success_and_waypoints():
    stats = protocol.evaluation.EpisodeStats(
        success=np.ones(4), collision=np.zeros(4), timeout=np.zeros(4),
        steps=np.full(4, 400), ret=np.zeros(4), waypoints=np.full(4, 5.0),
        distance=np.ones(4), nonfinite=np.zeros(4), target=np.zeros((4, 3)))
    r = protocol.Result("3DDC-D", 2, "waypoint", True, 4, 0, "runs/x", 10, protocol.metrics(
        stats, 0.2, 5), stats, 1.0, 0.2, 5, train_seed=0)
    table = report.markdown_tables({(2, "waypoint", "3DDC-D"): protocol.Cell([r])})
    row = [line for line in table.splitlines() if line.startswith("| 2 | 3DDC-D")][0]
    assert ("| 1 | 100 [100, 100] | 41 % | beats / beats | 80.00 [80.00, 80.00] | 85.88 ± "
            "67.88 |") in row
    assert "| 100.0 [100.0, 100.0] | 51.632 % |" in row
    # Collisions and time-outs per seed: a mean over the seeds, to one decimal.
    seeds = [dataclasses.replace(r, train_seed=k, metrics={**r.metrics, "n_collision": n})
             for k, n in enumerate((0, 1, 1))]
    table = report.markdown_tables({(2, "waypoint", "3DDC-D"): protocol.Cell(seeds)})
    row = [line for line in table.splitlines() if line.startswith("| 2 | 3DDC-D")][0]
    assert "| 51.632 % | 0.7 | 0.0 |" in row


def test_bootstrap_interval_on_constructed_data():
    """Known mean and coverage: seeds whose true success differs (0.6-0.9) and 50 trials
    each; over 200 synthetic experiments of 10 seeds the 95 % interval holds the true mean
    of the seed population in about 95 % of them (the percentile bootstrap runs a little
    short with few seeds)."""
    # No spread at all: the interval is the value itself.
    assert protocol.bootstrap_interval([np.ones(100)] * 3) == (1.0, 1.0, 1.0)
    mean, low, high = protocol.bootstrap_interval([np.r_[np.ones(50), np.zeros(50)]])
    assert mean == 0.5 and 0.38 < low < 0.42 and 0.58 < high < 0.62  # binomial: +-0.098
    rng = np.random.default_rng(1)
    hits = []
    for i in range(200):
        p = rng.uniform(0.6, 0.9, 10)  # the seeds' true success rates, population mean 0.75
        seeds = [(rng.random(50) < q).astype(float) for q in p]
        _, low, high = protocol.bootstrap_interval(seeds, resamples=1000, seed=i)
        hits.append(low <= 0.75 <= high)
    assert 0.88 <= np.mean(hits) <= 0.99, np.mean(hits)
    # More seeds, a narrower interval.
    few = protocol.bootstrap_interval([np.full(10, q) for q in (0.6, 0.9)])
    many = protocol.bootstrap_interval([np.full(10, q) for q in (0.6, 0.9) * 8])
    assert many[2] - many[1] < few[2] - few[1]


def test_verdicts_use_the_interval():
    assert report._verdict(70, 80, 63) == "beats"
    assert report._verdict(55, 70, 63) == "ties"
    assert report._verdict(40, 60, 63) == "misses"


def test_the_chosen_checkpoint_is_the_best_on_the_mission_then_the_tie_breaks():
    assert protocol.choose_step({100: (0.9, 1.0, 1.0), 200: (0.95, 0.5, 0.5)}) == 200
    assert protocol.choose_step({100: (0.9, 0.9, 1.0), 200: (0.9, 0.8, 1.0)}) == 100
    assert protocol.choose_step({100: (0.9, 0.9, 0.7), 200: (0.9, 0.9, 0.6)}) == 100
    assert protocol.choose_step({100: (0.9, 0.9, 0.7), 300: (0.9, 0.9, 0.7)}) == 300


@pytest.mark.slow
def test_choose_flies_every_kept_checkpoint_compiling_each_setting_once(tmp_path, capsys):
    group = tmp_path / "group"  # a group of two seeds: --choose chooses for each
    cfg = TrainConfig(algo="td3", mlp_hidden=32, env=EnvConfig(scenario="random"),
                      keep_checkpoints=True)
    agent = make_agent(cfg)
    for seed in (0, 1):
        for step in (100, 200, 300):  # different untrained actors
            params, _ = agent.init(jax.random.PRNGKey(10 * seed + step))
            checkpoint.save(checkpoint.seed_dir(group, seed), step, {"unused": np.zeros(1)},
                            params.actor, cfg)
        checkpoint.write_config_json(checkpoint.seed_dir(group, seed), cfg)
    before = set(protocol._ROLLOUTS)

    def compiled():  # the env's programs and the policies' compiled since `before`
        new = [k[0] for k in protocol._ROLLOUTS if k not in before]
        return new.count("flight"), new.count("actor")

    args = ["--run-dir", str(group), "--choose", "--last", "2", "--trials", "4",
            "--episode-length", "30"]
    assert eval_py.main(args) == 0
    assert compiled() == (3, 1)  # the env's per setting, the actor's once: not per step
    printed = capsys.readouterr().out
    chosen = []
    for seed in (0, 1):
        out = checkpoint.seed_dir(group, seed) / "choose-seed1"
        data = json.loads((out / "choose.json").read_text())
        assert sorted(data["steps"]) == ["200", "300"] and data["seed"] == 1
        successes = {int(s): tuple(m[n]["success"] for n in protocol.CHOICE_SETTINGS)
                     for s, m in data["steps"].items()}
        assert data["chosen"] == protocol.choose_step(successes)
        assert f"| {data['chosen']} (chosen) |" in (out / "choose.md").read_text()
        chosen.append(f"seed {seed} step {data['chosen']}")
    assert "chosen: " + ", ".join(chosen) in printed
    run, out = checkpoint.seed_dir(group, 0), checkpoint.seed_dir(group, 0) / "choose-seed1"
    worlds = {int(r["world"]) for r in read_csv(out / "trials" / "held-out-step200.csv")}
    assert min(worlds) >= 2 ** 30  # held-out worlds
    nav = read_csv(out / "trials" / "nav-step300.csv")
    baseline = tmp_path / "seed0"  # the validation trials are not the protocol's
    eval_py.main(["--run-dir", str(run), "--step", "300", "--scenario", "2", "--trials", "4",
                  "--episode-length", "30", "--no-figure", "--out", str(baseline)])
    assert compiled() == (3, 1)  # the same compiled navigation env and actor
    test = read_csv(baseline / "3DDC-D-s2-nav-seed0-step300.csv")
    assert [r["target_x"] for r in nav] != [r["target_x"] for r in test]
    assert eval_py.main(["--run-dir", str(run), "--choose", "--last", "1", "--trials", "4",
                         "--episode-length", "30", "--out", str(tmp_path / "one")]) == 0
    assert json.loads((tmp_path / "one" / "choose.json").read_text())["steps"].keys() == {"300"}
    with pytest.raises(SystemExit):  # results are never replaced silently
        eval_py.main(args)


def test_a_group_folder_is_no_run_and_the_message_names_its_seeds(tmp_path):
    for seed in (0, 2):
        fake_run(checkpoint.seed_dir(tmp_path / "group", seed), seed=seed)
    with pytest.raises(checkpoint.CheckpointError) as err:
        load_policy(tmp_path / "group")
    assert str(err.value) == (
        f"no checkpoint in {tmp_path / 'group'}: it holds a group of seeds 0, 2; give one "
        f"seed's run, e.g. {tmp_path / 'group' / 'seed0'}")


def choice(run_dir, chosen, seed=1):
    """What `eval.py --choose` leaves in a run (only the part that --step chosen reads)."""
    (run_dir / f"choose-seed{seed}").mkdir(parents=True)
    (run_dir / f"choose-seed{seed}" / "choose.json").write_text(json.dumps({"chosen": chosen}))


@pytest.mark.parametrize("mode", [[], ["--held-out"]])
def test_step_chosen_flies_the_checkpoint_that_choose_chose_for_each_seed(
        mode, tmp_path, monkeypatch):
    group = tmp_path / "runs" / "group"  # outputs beside it, in tmp_path
    for seed, chosen in ((0, 200), (2, 100)):
        for step in (100, 200, 300):
            fake_run(checkpoint.seed_dir(group, seed), step=step, seed=seed)
        choice(checkpoint.seed_dir(group, seed), chosen)
    loaded, load = [], eval_modes.load_policy

    def record(run_dir, step=None):
        loaded.append((run_dir.name, step))
        return load(run_dir, step)

    def stop(*args, **kwargs):
        raise SystemExit(0)  # every checkpoint is loaded before the first rollout

    monkeypatch.setattr(eval_modes, "load_policy", record)
    monkeypatch.setattr(protocol, "evaluate", stop)
    for run_dir, want in ((group, [("seed0", 200), ("seed2", 100)]),
                          (group / "seed2", [("seed2", 100)])):
        loaded.clear()
        with pytest.raises(SystemExit):
            eval_py.main(["--run-dir", str(run_dir), "--step", "chosen", *mode,
                          *([] if mode else TRIALS), "--out", str(tmp_path / run_dir.name)])
        assert loaded == want


@pytest.mark.parametrize("contents, message", [
    (None, "no checkpoint chosen in {run}: run eval.py --run-dir {run} --choose first"),
    ("two", "{run} holds choices on 2 validation sets (choose-seed1, choose-seed2)"),
    ("{", "choose.json is unreadable (JSONDecodeError"),
    ('{"chosen": "300"}', "choose.json is unreadable (chosen: '300', not a step)"),
    ('{"chosen": 400}', "no checkpoint 400 in {run} (its checkpoints: 1600)"),
])
def test_step_chosen_without_a_usable_choice_is_one_line_and_exit_2(
        contents, message, tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    if contents == "two":
        choice(run, 1600, seed=1)
        choice(run, 1600, seed=2)
    elif contents is not None:
        (run / "choose-seed1").mkdir()
        (run / "choose-seed1" / "choose.json").write_text(contents)
    with pytest.raises(SystemExit) as exit_:
        eval_py.main(["--run-dir", str(run), "--step", "chosen", *TRIALS])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message.format(run=run) in err[0], err


@pytest.mark.slow
def test_a_group_folder_flies_every_seed_and_gives_the_figures_over_seeds(tmp_path, capsys):
    group = tmp_path / "group"
    for seed in (0, 1):  # two different untrained actors
        fake_run(checkpoint.seed_dir(group, seed), seed=seed, key=seed)
    assert eval_py.main(["--run-dir", str(group), *TRIALS, "--no-figure"]) == 0
    printed = capsys.readouterr().out
    stem = "3DDC-D-s1-nav-seed0"
    times = [np.array([float(r["time_s"]) for r in read_csv(
        checkpoint.seed_dir(group, seed) / "eval" / f"{stem}.csv")]) for seed in (0, 1)]
    assert not np.array_equal(*times)  # two agents, two sets of flights
    data = json.loads((group / "eval" / f"{stem}.json").read_text())
    cell = data["cells"][0]
    assert [r["train_seed"] for r in data["runs"]] == cell["train_seeds"] == [0, 1]
    mean, low, high = protocol.bootstrap_interval(times)
    assert np.isclose(cell["time_all"], mean, atol=0.01)
    assert np.isclose(cell["time_all_low"], low, atol=0.01)
    assert np.isclose(cell["time_all_high"], high, atol=0.01)
    assert np.isclose(mean, np.mean([t.mean() for t in times]))
    assert "3DDC-D over training seeds 0, 1 (checkpoints 1600, 1600): success" in printed
    with pytest.raises(SystemExit):  # results are never replaced silently
        eval_py.main(["--run-dir", str(group), *TRIALS, "--no-figure"])


@pytest.mark.parametrize("mode", [[], ["--choose"], ["--held-out"]])
def test_evaluations_fly_the_papers_collision_range_whatever_the_run_trained_with(
        mode, tmp_path, monkeypatch):
    run = fake_run(tmp_path / "run", env={"collision_range": 0.6, "scenario": "random"})
    flown = []

    def record(env, *args):
        flown.append(env.config.collision_range)
        raise SystemExit(0)  # the env is what is checked, not the rollout

    monkeypatch.setattr(protocol, "evaluate_all", record)
    with pytest.raises(SystemExit):
        eval_py.main(["--run-dir", str(run), "--out", str(tmp_path / "out"), *mode]
                     + ([] if mode else ["--scenario", "2"]))
    assert flown == [EnvConfig().collision_range] == [0.5]


def test_blocked_targets_weight_one_evaluation_and_name_its_outputs(tmp_path, monkeypatch,
                                                                    capsys):
    """A run trained with blocked targets is evaluated on the paper's targets; given
    --blocked-targets, an evaluation draws its own and its outputs' stem says so."""
    run = fake_run(tmp_path / "run", env={"scenario": 2, "blocked_targets": 0.5})
    flown, names = [], []

    def record(env, trials, seed, policy=None, run_dir=None):
        flown.append(env.config.blocked_targets)
        raise SystemExit(0)  # the env is what is checked, not the rollout

    def new_output(out, overwrite, files=None, what=None):
        names.extend(files)

    monkeypatch.setattr(protocol, "evaluate", record)
    monkeypatch.setattr(eval_modes.paths, "check_new_output", new_output)
    for extra in ([], ["--blocked-targets", "1"]):
        with pytest.raises(SystemExit):
            eval_py.main(["--run-dir", str(run), "--out", str(tmp_path / "out"), *extra])
    assert flown == [0.0, 1.0]
    assert names[0] == "3DDC-D-s2-nav-seed0.json"
    assert "3DDC-D-s2-nav-seed0-blocked1.json" in names
    for mode in (["--paper"], ["--held-out"], ["--choose", "--seed", "1"]):
        with pytest.raises(SystemExit) as exit_:
            eval_py.main(["--run-dir", str(run), "--blocked-targets", "1", *mode])
        assert exit_.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--blocked-targets weights one evaluation" in err[0], err


@pytest.mark.parametrize("make, args, message", [
    (lambda d: fake_run(d, env={"num_beams": 10}), [],
     "takes observations of size 16, the evaluation env (scenario 1, nav) gives 26"),
    (fake_run, ["--approach", "3DDC-S"], "is a 3DDC-D run, not 3DDC-S"),
    (lambda d: d.mkdir(), [], "no checkpoint in"),
])
def test_bad_runs_are_one_line_and_exit_2(make, args, message, tmp_path, capsys):
    run = tmp_path / "run"
    make(run)
    with pytest.raises(SystemExit) as exit_:
        eval_py.main(["--run-dir", str(run), *TRIALS, *args])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


@pytest.mark.slow
def test_held_out_worlds_side_by_side_with_bug2(tmp_path):
    run = fake_run(tmp_path / "run", env={"scenario": 2})
    out = tmp_path / "held"
    assert eval_py.main(["--held-out", "--run-dir", str(run), "--trials", "4",
                         "--episode-length", "30", "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    assert [r["approach"] for r in data] == ["3DBUG2", "3DDC-D"]
    trials = [read_csv(out / "trials" / f"{n}.csv") for n in ("3DBUG2", "3DDC-D-seed0")]
    worlds_flown = [[int(r["world"]) for r in t] for t in trials]
    assert worlds_flown[0] == worlds_flown[1]  # the same worlds for both
    assert min(worlds_flown[0]) >= 2 ** 30  # held out: training draws ids below 2^30
    for r, t in zip(data, trials):
        by = r["metrics"]["trials_by_obstacles"]
        assert sum(by.values()) == 4
        counts = sorted({int(x["obstacles"]) for x in t})
        assert sorted(int(k) for k in by) == counts
    table = (out / "held-out.md").read_text()
    assert "3DBUG2" in table and "3DDC-D" in table and "obst." in table
    assert (out / "worlds.png").stat().st_size > 0 and (out / "obstacles.png").stat().st_size
    with pytest.raises(SystemExit):  # results are never replaced silently
        eval_py.main(["--held-out", "--trials", "4", "--out", str(out)])


@pytest.mark.slow
def test_held_out_takes_a_groups_seeds_and_keeps_two_runs_of_one_seed_apart(tmp_path):
    group, other = tmp_path / "group", tmp_path / "other"
    for seed, chosen in ((0, 100), (1, 200)):
        for step in (100, 200):
            fake_run(checkpoint.seed_dir(group, seed), step=step, seed=seed, key=step + seed,
                     env={"scenario": 2})
        choice(checkpoint.seed_dir(group, seed), chosen)
    fake_run(other, step=300, key=7, env={"scenario": 2})  # seed 0 as well
    choice(other, 300)
    out = tmp_path / "held"
    assert eval_py.main(["--held-out", "--run-dir", str(group), "--run-dir", str(other),
                         "--step", "chosen", "--trials", "4", "--episode-length", "30",
                         "--out", str(out), "--no-figure"]) == 0
    data = json.loads((out / "results.json").read_text())
    assert [(r["run_dir"], r["checkpoint_step"]) for r in data["runs"]] == [
        (None, None), (str(group / "seed0"), 100), (str(group / "seed1"), 200),
        (str(other), 300)]
    assert [c["train_seeds"] for c in data["cells"]] == [[0, 1]]  # the group's cell only
    ours = [r["metrics"]["success"] for r in data["runs"][1:3]]
    assert np.isclose(data["cells"][0]["success"], np.mean(ours))
    assert sorted(p.name for p in (out / "trials").iterdir()) == [
        "3DBUG2.csv", "3DDC-D-seed0-other.csv", "3DDC-D-seed0.csv", "3DDC-D-seed1.csv"]
    assert ("3DDC-D over training seeds 0, 1 (checkpoints 100, 200): success"
            in (out / "held-out.md").read_text())


def test_results_name_a_shipped_agent_from_the_working_folder(tmp_path, monkeypatch):
    """--policy NAME's run folder, as results.json records it: from the working folder
    where it lies inside it (policies/NAME in a checkout), else absolute."""
    (tmp_path / "policies" / "x").mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    assert eval_py._relative(tmp_path / "policies" / "x") == Path("policies") / "x"
    assert eval_py._relative(Path("/elsewhere/y")) == Path("/elsewhere/y")
