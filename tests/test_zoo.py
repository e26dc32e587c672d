"""The shipped agents (uavjax.zoo, policies/): a run's actor shipped by name is what
load_policy, export, eval.py and --init-from read; the agents in the repository match their
manifest's hashes, load in JAX and onnxruntime alike, and fly (the regression guard)."""

import dataclasses
import json
from pathlib import Path

import jax
import numpy as np
import pytest
from stub_env import TINY, StubEnv
from test_cli import one_line_exit_2

import uavjax
from uavjax import checkpoint, export, training, zoo
from uavjax.agents.config import TrainConfig

SHIPPED = zoo.names()
# The guard flies one shipped agent per approach and one per world family (each its own
# program to compile; the others share their code paths): the first of each in the
# manifest. `python -m uavjax.zoo check` flies every one on all its settings.
GUARDED: list[str] = []
for _key in ("approach", "worlds"):
    for _name in SHIPPED:
        if zoo.entry(_name)[_key] not in {zoo.entry(n)[_key] for n in GUARDED}:
            GUARDED.append(_name)
KEYS = {"approach", "algo", "net", "scenario", "task", "worlds", "command", "seed",
        "transitions", "commit", "cpu", "config", "files", "evaluations", "evaluated"}
# What a shipped agent may lose on another CPU (XLA rounds its kernels differently there)
# before the guard calls it broken.
GUARD_MARGIN = 0.15


@pytest.fixture
def zoo_dir(tmp_path, monkeypatch):
    """An empty policies/ folder of the tests' own."""
    root = tmp_path / "policies"
    root.mkdir()
    monkeypatch.setattr(zoo, "ROOT", root)
    monkeypatch.setattr(zoo, "MANIFEST", root / "manifest.json")
    return root


def ship_tiny(tmp_path, name="tiny-s1"):
    """A TINY run in the stub, shipped as `name` (no evaluations: they fly the real env)."""
    run = tmp_path / "run"
    training.train(TINY, run, progress=False, env=StubEnv())
    spec = zoo.add(run, name, "python train.py --algo td3 --scenario 1", evaluations=())
    return run, spec


@pytest.mark.slow
def test_a_shipped_run_is_read_by_name_everywhere_a_run_is(tmp_path, zoo_dir):
    run, spec = ship_tiny(tmp_path)
    assert zoo.names() == ["tiny-s1"] and spec["transitions"] == TINY.total_steps
    assert spec["files"] == zoo.files("tiny-s1") and "policy.onnx" in spec["files"]
    assert json.loads(zoo.MANIFEST.read_text())["policies"]["tiny-s1"]["seed"] == 0
    # only the actor and the config ship: no critics, optimiser states or replay buffer
    assert sorted(p.name for p in (zoo_dir / "tiny-s1" / "checkpoints" / "512").iterdir()
                  if p.is_dir()) == ["config", "policy"]
    mine, shipped = uavjax.load_policy(run), uavjax.load_policy("tiny-s1")
    assert shipped.config == mine.config and shipped.step == mine.step
    jax.tree.map(np.testing.assert_array_equal, shipped.params, mine.params)
    assert zoo.eval_dir(zoo_dir / "tiny-s1").parts[-3:] == ("runs", "tiny-s1", "eval")
    assert zoo.shown(zoo_dir / "tiny-s1") == "tiny-s1" and zoo.shown(run) == str(run)
    out = export.export("tiny-s1", tmp_path / "tiny.onnx")  # export by name
    assert out.read_bytes() == (zoo_dir / "tiny-s1" / zoo.ONNX).read_bytes()
    assert zoo.check(["tiny-s1"]) == []
    (zoo_dir / "tiny-s1" / "config.json").write_text("{}")
    assert "config.json is missing or differs" in zoo.check(["tiny-s1"])[0]
    with pytest.raises(checkpoint.CheckpointError, match="nor is it the name of a shipped "
                                                          "policy: tiny-s1"):
        uavjax.load_policy("no-such-agent")
    with pytest.raises(zoo.UsageError, match="shipped already"):
        zoo.add(run, "tiny-s1", "python train.py")


def test_check_update_records_what_is_flown_now(tmp_path, zoo_dir, monkeypatch):
    """`check` reports a figure that differs from the manifest's; `check --update` records
    the flown figures instead, with the commit and CPU that flew them, and the next
    `check` finds the agent as shipped."""
    ship_tiny(tmp_path)
    entries = zoo.manifest()
    figures = {"success": 0.5, "collision": 0.5, "timeout": 0.0, "time_all": 9.0,
               "waypoint_pct": 50.0}
    entries["tiny-s1"]["evaluations"] = [{"setting": "guard", "trials": 20, "seed": 0}
                                         | figures]
    zoo._write_manifest(entries)
    flown = figures | {"success": 0.55, "collision": 0.45}
    monkeypatch.setattr(zoo, "evaluate", lambda name, setting, trials, seed: flown)
    assert "where the manifest has" in zoo.check(["tiny-s1"])[0]
    assert zoo.check(["tiny-s1"], update=True) == []
    spec = zoo.entry("tiny-s1")
    assert spec["evaluations"] == [{"setting": "guard", "trials": 20, "seed": 0} | flown]
    assert spec["evaluated"] == {"commit": zoo._commit(), "cpu": zoo._cpu()}
    assert zoo.check(["tiny-s1"]) == []


def test_init_from_a_shipped_agent_starts_from_its_actor_and_fresh_critics(tmp_path, zoo_dir):
    run, _ = ship_tiny(tmp_path, "3DDC-D-s1")
    assert zoo.paper_names() == ["3DDC-D-s1"]  # named as the paper's 3DDC-D of scenario 1
    tuned = tmp_path / "tuned"
    cfg = dataclasses.replace(TINY, init_from="3DDC-D-s1", total_steps=16 * 8)
    training.train(cfg, tuned, progress=False, env=StubEnv())
    first = np.genfromtxt(tuned / "progress.csv", delimiter=",", names=True)[0]
    last = np.genfromtxt(run / "progress.csv", delimiter=",", names=True)[-1]
    for key in ("eval_success", "eval_return"):  # step 0 flies the shipped actor
        assert first[key] == last[key]
    # the critics are fresh: those of a run started from scratch with this seed
    template = training.seed_state(training.make_trainer(TINY, StubEnv()).init(), 0)
    fresh = template.params.critic
    ts = training._init_learners([zoo_dir / "3DDC-D-s1"], [0],
                                 training.stack_states([template]))
    got = training.seed_state(ts, 0).params
    jax.tree.map(np.testing.assert_array_equal, got.critic, fresh)
    jax.tree.map(np.testing.assert_array_equal, got.actor,
                 uavjax.load_policy("3DDC-D-s1").params)


def test_rebuild_runs_a_fine_tuned_agent_s_commands_in_order_into_its_own_folders(
        tmp_path, zoo_dir, capsys, monkeypatch):
    first = "python train.py --algo td3 --scenario random --run-dir runs/td3-random"
    tuned = ("python train.py --algo td3 --init-from runs/td3-random --nav-targets 3 "
             "--run-dir runs/td3-mission")
    zoo.MANIFEST.write_text(json.dumps({"policies": {
        "one": {"command": "python train.py --algo sac"},
        "two": {"command": f"{first} && {tuned}", "transitions": 96},
        "bad": {"command": "python train.py --algo td3 && python train.py --init-from x"}}}))
    [one] = zoo.rebuild_commands("one")
    assert one[2:] == ["--algo", "sac", "--run-dir", str(Path("runs") / "rebuild-one")]
    out = tmp_path / "rebuilt"
    random_run, mission = zoo.rebuild_commands("two", out)
    assert random_run[1].endswith("train.py") and mission[1] == random_run[1]
    assert random_run[2:] == ["--algo", "td3", "--scenario", "random", "--run-dir",
                              f"{out}-td3-random"]
    assert mission[2:] == ["--algo", "td3", "--init-from", f"{out}-td3-random",
                           "--nav-targets", "3", "--run-dir", str(out)]
    called = []
    monkeypatch.setattr(zoo.subprocess, "call", lambda c: called.append(c) or 0)
    assert zoo.main(["rebuild", "two", "--run-dir", str(out)]) == 0
    assert called == [random_run, mission]
    assert f"checkpoint 96 of {out}" in capsys.readouterr().out
    monkeypatch.setattr(zoo.subprocess, "call", lambda c: called.append(c) or 3)
    assert zoo.main(["rebuild", "two", "--run-dir", str(out)]) == 3  # stops at a failure
    assert called[2:] == [random_run]
    assert "has no --run-dir" in one_line_exit_2(zoo.main, ["rebuild", "bad"], capsys)
    assert "has no --run-dir" in one_line_exit_2(  # refused before anything is written
        zoo.main, ["add", str(tmp_path), "x", "--command", "python train.py && python "
                   "train.py"], capsys)
    assert not (zoo_dir / "x").exists()
    with pytest.raises(zoo.UsageError, match="not a train.py command"):
        zoo.stages("python eval.py --paper")


def test_add_records_the_mission_of_the_agent_s_worlds():
    settings = {scenario: [e[0] for e in zoo.evaluations_for(scenario, True)]
                for scenario in (1, 2, "random")}
    assert settings[1] == settings[2] == ["nav", "guard", "waypoint"]
    assert settings["random"] == ["nav", "guard", "nav-s2", "waypoint-s2"]
    assert zoo.evaluations_for("random", False) == zoo.EVALUATIONS
    assert zoo.SETTINGS["waypoint-s2"] == {"scenario": 2, "task": "waypoint"}


def test_unknown_shipped_names_are_one_line(capsys, zoo_dir):
    import eval as eval_cli

    assert "unknown policy 'nope'" in one_line_exit_2(eval_cli.main, ["--policy", "nope"],
                                                      capsys)
    assert "unknown policy 'nope'" in one_line_exit_2(zoo.main, ["rebuild", "nope"], capsys)


@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_agents_match_their_manifest(name):
    spec = zoo.entry(name)
    assert KEYS <= set(spec), KEYS - set(spec)
    assert spec["files"] == zoo.files(name)  # nothing missing, changed or added
    policy = uavjax.load_policy(name)
    assert policy.config == TrainConfig.from_json(spec["config"])
    assert policy.step == spec["transitions"]
    def options(words):  # the words but the run directories (rebuild_commands moves them)
        return [w for k, w in enumerate(words) if w not in ("--run-dir", "--init-from")
                and (k == 0 or words[k - 1] not in ("--run-dir", "--init-from"))]

    stages = zoo.stages(spec["command"])
    rebuilt = zoo.rebuild_commands(name)
    assert [options(c[2:]) for c in rebuilt] == [options(w) for w in stages]
    for earlier, later in zip(rebuilt, rebuilt[1:]):  # each fine-tunes the run before it
        assert later[later.index("--init-from") + 1] == earlier[-1]


@pytest.mark.parametrize("name", SHIPPED)
def test_each_shipped_onnx_model_acts_as_its_jax_policy(name):
    import onnxruntime as ort

    policy = uavjax.load_policy(name)
    session = ort.InferenceSession(str(zoo.ROOT / name / zoo.ONNX))
    obs = np.random.default_rng(0).uniform(0, 5, (8, policy.obs_size)).astype(np.float32)
    carry = policy.initial_carry((8,))
    feeds = {"obs": obs} | {n: np.asarray(c) for n, c in
                            zip(("carry_c", "carry_h"), jax.tree.leaves(carry))}
    action, *_ = session.run(None, feeds)
    np.testing.assert_allclose(action, np.asarray(policy(obs, carry)[0]), atol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("name", GUARDED)
def test_each_shipped_approach_still_flies(name, tmp_path):
    """The regression guard: `eval.py --policy NAME` on the manifest's guard trials (the
    first of the protocol's) succeeds at least as often as the manifest says, less
    GUARD_MARGIN. Fails where the env, the observation layout, the controller or the loader
    drift."""
    import eval as eval_cli

    guard = next(e for e in zoo.entry(name)["evaluations"] if e["setting"] == "guard")
    assert eval_cli.main(["--policy", name, "--trials", str(guard["trials"]), "--seed",
                          str(guard["seed"]), "--out", str(tmp_path), "--no-figure"]) == 0
    [written] = tmp_path.glob("*.json")
    [result] = json.loads(written.read_text())
    got = result["metrics"]["success"]
    assert got >= guard["success"] - GUARD_MARGIN, (name, got, guard)
