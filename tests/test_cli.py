"""Command lines: bad input is one clear line and exit code 2 (in-process, fast; and through
real subprocesses, so no traceback hides behind `main`); options come from the config
tree; train.py end to end (slow)."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

import eval as eval_py
import train as train_py
from conftest import learning_config
from uavjax import bench, checkpoint, cli, plot
from uavjax.agents.config import TrainConfig
from uavjax.configtree import diff
from uavjax.envs.config import EnvConfig

ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def one_line_exit_2(main, args, capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        main(args)
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


@pytest.mark.parametrize("args, message", [
    (["--algo", "ppo"], "invalid choice: 'ppo'"),
    (["--scenario", "3"], "invalid choice: 3"),
    (["--task", "race"], "invalid choice: 'race'"),
    (["--num-envs", "0"], "num_envs must be a positive integer, got 0"),
    (["--total-steps", "lots"], "expected an integer, got 'lots'"),
    (["--gamma", "nan"], "expected a finite number"),
    (["--gamma", "1.5"], "gamma must be in [0, 1)"),
    (["--episode-length", "0"], "episode_length must be a positive integer"),
    (["--target-z-range", "3", "1"], "target_z_range (3.0, 1.0) must lie inside"),
    (["--start", "0", "0"], "--start: expected 3 arguments"),
    (["--approach", "3DDC-D", "--algo", "sac"], "--approach sets --algo and --net"),
    (["--approach", "PPO"], "invalid choice: 'PPO'"),
    (["--net", "mlp", "--seq-len", "8"], "--seq-len applies to the lstm"),
    (["--batch-size", "100"], "must be a multiple of seq_len"),
    (["--resume", "no/such/run"], "run directory not found"),
    (["--run-dir", "README.md/run"], "README.md is a file, not a folder"),
])
def test_train_bad_input_is_one_line_and_exit_2(args, message, capsys):
    assert message in one_line_exit_2(train_py.main, args, capsys)


@pytest.mark.parametrize("args, message", [
    (["--trials", "0"], "expected a positive integer"),
    (["--run-dir", "no/such/run"], "run directory not found"),
    ([], "give --run-dir RUN (a trained policy) or --approach bug2, or --paper"),
    (["--approach", "bug2", "--run-dir", "."], "--approach bug2 takes no --run-dir"),
    (["--approach", "ppo", "--run-dir", "."], "unknown approach 'ppo'"),
    (["--paper", "--scenario", "1"], "use --scenarios and --tasks"),
    (["--approach", "bug2", "--task", "race"], "invalid choice: 'race'"),
    (["--approach", "bug2", "--runs", "runs"], "--runs goes with --paper"),
    (["--paper", "--runs", "/nonexistent"], "runs folder not found: /nonexistent"),
    (["--approach", "bug2", "--out", "README.md/x"], "README.md is a file, not a folder"),
    (["--paper", "--runs", "docs", "--out", "README.md/x"], "README.md is a file"),
])
def test_eval_bad_input_is_one_line_and_exit_2(args, message, capsys):
    assert message in one_line_exit_2(eval_py.main, args, capsys)


def test_eval_paper_never_replaces_results_without_overwrite(tmp_path, capsys):
    out = tmp_path / "published"
    out.mkdir()
    (out / "tables.md").write_text("the published tables\n")
    message = one_line_exit_2(eval_py.main, ["--paper", "--runs", str(tmp_path), "--out",
                                             str(out)], capsys)
    assert "already holds results (tables.md); pass --overwrite" in message
    assert (out / "tables.md").read_text() == "the published tables\n"
    assert eval_py.PAPER_OUT == Path("runs") / "paper"  # the default is not docs/


def test_single_eval_never_replaces_its_files_without_overwrite(tmp_path, capsys):
    (tmp_path / "3DBUG2-s1-nav-seed0.json").write_text("{}")
    message = one_line_exit_2(eval_py.main, ["--approach", "bug2", "--scenario", "1",
                                             "--out", str(tmp_path)], capsys)
    assert "already holds results (3DBUG2-s1-nav-seed0.json)" in message


@pytest.mark.parametrize("main, args, message", [
    (bench.main, ["env", "--num-envs", "-4"], "expected a positive integer"),
    (bench.main, ["fly"], "invalid choice: 'fly'"),
    (plot.main, ["no/such/run"], "no episodes.csv in no/such/run"),
])
def test_bench_and_plot_bad_input(main, args, message, capsys):
    assert message in one_line_exit_2(main, args, capsys)


def test_every_config_field_is_an_option_with_its_help_and_default(capsys):
    parser, names = train_py._parser()
    env_fields = [f"env.{n}" for n in EnvConfig.__dataclass_fields__]
    train_fields = [n for n in TrainConfig.__dataclass_fields__ if n != "env"]
    assert sorted(names) == sorted(train_fields + env_fields)
    text = parser.format_help()
    for snippet in ("--updates-per-step UPDATES_PER_STEP", "(default 500,000)",
                    "--wind-sigma WIND_SIGMA", "--no-wind", "--target-z-range X X",
                    "(default 0.5 4.0)", "(70 % of the top speed)"):
        assert snippet in " ".join(text.split()), snippet
    args = parser.parse_args(["--no-wind", "--scenario", "1", "--batch-size", "64",
                              "--start", "1", "2", "3"])
    cfg = cli.build_config(TrainConfig, cli.given_options(args, names))
    assert cfg.batch_size == 64
    assert cfg.env == EnvConfig(scenario=1, wind=False, start=(1.0, 2.0, 3.0))


@pytest.mark.parametrize("args, message", [
    (["train.py", "--run-dir", "README.md/x"], "is a file, not a folder"),
    (["eval.py", "--paper", "--runs", "/nonexistent"], "runs folder not found"),
])
def test_scripts_exit_2_without_a_traceback(args, message):
    out = run(*args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr


def as_options(cfg: TrainConfig) -> list[str]:
    """The train.py options that give `cfg` (its fields that differ from the defaults)."""
    out = []
    for name, _, value in diff(TrainConfig(), cfg):
        name = name.split(".")[-1]
        if isinstance(value, bool):
            out.append(cli.flag(name if value else "no_" + name))
        else:
            out += [cli.flag(name), *map(str, value if isinstance(value, tuple) else [value])]
    return out


@pytest.mark.slow
def test_train_runs_resumes_and_refuses_a_mismatched_resume(tmp_path, capsys):
    """train.py in-process with the shapes of test_training's td3 learning run (one
    compiled trainer for both): two chunks of 800 transitions, then a resume to three."""
    run_dir = tmp_path / "run"
    options = as_options(learning_config("td3", total_steps=1600, eval_every=800))
    assert train_py.main([*options, "--run-dir", str(run_dir), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "td3 (lstm), scenario 1, nav, no wind, 16 envs, 1,600 steps" in out
    assert "eval success" in out and "Failed to import warp" not in out
    for name in ("config.json", "progress.csv", "episodes.csv", "checkpoints", "tb"):
        assert (run_dir / name).exists()
    assert [r["step"] for r in csv.DictReader(open(run_dir / "progress.csv"))] == \
        ["0", "800", "1600"]
    # Longer: resume continues from the last checkpoint.
    assert train_py.main(["--resume", str(run_dir), "--total-steps", "2400",
                          "--no-progress"]) == 0
    assert checkpoint.latest_step(run_dir) == 2400
    assert len(list(csv.DictReader(open(run_dir / "episodes.csv")))) > 0
    for args, message in ((["--algo", "sac"], "was trained with algo='td3', not 'sac'"),
                          (["--num-envs", "4"], "was trained with num_envs=16, not 4"),
                          (["--wind"], "was trained with env.wind=False, not True")):
        assert message in one_line_exit_2(train_py.main, ["--resume", str(run_dir), *args],
                                          capsys)
    assert "already holds a run" in one_line_exit_2(
        train_py.main, [*options, "--run-dir", str(run_dir)], capsys)


def test_resume_of_a_corrupt_run_is_one_line(tmp_path, capsys):
    run_dir = tmp_path / "run"
    (run_dir / "checkpoints" / "128").mkdir(parents=True)
    (run_dir / "checkpoints" / "128" / "config").write_text("{not json")
    assert "checkpoint" in one_line_exit_2(train_py.main, ["--resume", str(run_dir)], capsys)
