"""eval.py: single evaluations (BUG2 and a checkpoint), paired trials, the --paper sweep's
tables and figures, run discovery and bad input. Scenario 1, 8 trials: every test here
shares the same two compiled rollouts."""

import csv
import json

import jax
import numpy as np
import pytest

import eval as eval_py
from uavjax import checkpoint, sweep
from uavjax.agents.config import TrainConfig
from uavjax.agents.learner import make_agent
from uavjax.envs.config import make_config

TRIALS = ["--scenario", "1", "--trials", "8"]


def fake_run(run_dir, step=1600, **overrides):
    """A run directory with an untrained actor's checkpoint (the plumbing, not the skill)."""
    cfg = TrainConfig(**{"algo": "td3", "scenario": 1, "mlp_hidden": 32, **overrides}).resolve()
    env_cfg = make_config(**cfg.env_kwargs())
    agent = make_agent(cfg, env_cfg, env_cfg.num_beams + 6)
    params, _ = agent.init(jax.random.PRNGKey(0))
    checkpoint.save(run_dir, step, {"unused": np.zeros(1)}, params.actor, cfg)
    checkpoint.write_config_json(run_dir, cfg)
    return run_dir


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_bug2_reaches_every_target_in_the_empty_arena_in_wind(tmp_path, capsys):
    assert eval_py.main(["--approach", "bug2", *TRIALS, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "success                           100 % (8/8)" in out
    summary = json.loads((tmp_path / "3DBUG2-s1-nav-seed0.json").read_text())[0]
    assert summary["approach"] == "3DBUG2" and summary["wind"] and summary["trials"] == 8
    m = summary["metrics"]
    assert m["success"] == 1.0 and m["n_collision"] == 0 and m["n_timeout"] == 0
    rows = read_csv(tmp_path / "3DBUG2-s1-nav-seed0.csv")
    assert len(rows) == 8 and all(r["success"] == "1" for r in rows)
    times = np.array([float(r["time_s"]) for r in rows])
    assert np.isclose(times.mean(), m["time_all"]) and np.isclose(times.std(), m["time_all_std"])
    assert (tmp_path / "3DBUG2-s1-nav-seed0.png").stat().st_size > 10_000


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


def test_paper_sweep_writes_tables_beside_the_papers_numbers(tmp_path, capsys):
    runs = tmp_path / "runs"
    fake_run(runs / "short", step=1600)
    fake_run(runs / "long", step=3200)  # of two 3DDC-D runs, the one trained longest
    fake_run(runs / "calm", step=9600, wind=False)  # not the paper's protocol: ignored
    found = sweep.find_runs(runs)
    assert found == {("3DDC-D", 1): runs / "long"}
    out = tmp_path / "paper"
    assert eval_py.main(["--paper", "--runs", str(runs), "--scenarios", "1", "--tasks", "nav",
                         "--trials", "8", "--out", str(out)]) == 0
    tables = (out / "tables.md").read_text()
    assert "Table 1: navigation task" in tables and "Table 2" not in tables
    rows = {line.split(" | ")[1]: line for line in tables.splitlines()
            if line.startswith("| 1 |")}
    assert list(rows) == list(sweep.ORDER)
    assert "not trained" in rows["3DDC-S"] and "not trained" in rows["3DNDRL-D"]
    bug2_row = rows["3DBUG2"].split(" | ")
    assert bug2_row[2:5] == ["100 %", "100 %", "ties"] and "21.92 ± 1.34" in rows["3DBUG2"]
    assert "`long` (3200)" in rows["3DDC-D"]
    results = json.loads((out / "results.json").read_text())
    assert [r["approach"] for r in results] == ["3DDC-D", "3DBUG2"]
    assert (out / "trials" / "3DBUG2-s1-nav.csv").is_file()
    assert (out / "trajectories-s1-nav.png").stat().st_size > 10_000
    assert "no run found, skipped" in capsys.readouterr().out


def test_waypoint_verdicts_compare_success_and_waypoints():
    stats = sweep.evaluation.EpisodeStats(
        success=np.ones(4), collision=np.zeros(4), timeout=np.zeros(4),
        steps=np.full(4, 400), ret=np.zeros(4), waypoints=np.full(4, 5.0),
        distance=np.ones(4), nonfinite=np.zeros(4), target=np.zeros((4, 3)))
    r = sweep.Result("3DDC-D", 2, "waypoint", True, 4, 0, "runs/x", 10, sweep.metrics(
        stats, 0.2, 5), stats, 1.0)
    table = sweep.markdown_tables({(2, "waypoint", "3DDC-D"): r})
    row = [line for line in table.splitlines() if line.startswith("| 2 | 3DDC-D")][0]
    assert "| 100 % | 41 % | beats / beats | 80.00 ± 0.00 | 85.88 ± 67.88 |" in row
    assert "| 100.0 % | 51.632 % |" in row


@pytest.mark.parametrize("make, args, message", [
    (lambda d: fake_run(d, env_overrides={"num_beams": 10}), [],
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
