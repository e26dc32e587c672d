"""Command lines: bad input is one clear line and exit code 2; nothing pretends to work."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args, message", [
    (["train.py", "--algo", "ppo"], "invalid choice: 'ppo'"),
    (["train.py", "--scenario", "3"], "invalid choice: 3"),
    (["train.py", "--task", "race"], "invalid choice: 'race'"),
    (["train.py", "--num-envs", "0"], "expected a positive integer"),
    (["train.py", "--total-steps", "lots"], "expected a positive integer"),
    (["eval.py", "--trials", "0"], "expected a positive integer"),
    (["eval.py", "--run-dir", "no/such/run"], "run directory not found"),
    (["eval.py"], "give --run-dir RUN (a trained policy) or --approach bug2, or --paper"),
    (["eval.py", "--approach", "bug2", "--run-dir", "."], "--approach bug2 takes no --run-dir"),
    (["eval.py", "--paper", "--scenario", "1"], "use --scenarios and --tasks"),
    (["eval.py", "--approach", "bug2", "--task", "race"], "invalid choice: 'race'"),
    (["-m", "uavjax.bench", "env", "--num-envs", "-4"], "expected a positive integer"),
    (["-m", "uavjax.bench", "fly"], "invalid choice: 'fly'"),
])
def test_bad_input_is_one_line_and_exit_2(args, message):
    out = run(*args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr


TINY = ["--scenario", "1", "--no-wind", "--total-steps", "256", "--num-envs", "8",
        "--chunk-steps", "16", "--eval-every", "128", "--eval-episodes", "4",
        "--buffer-size", "1024", "--learning-starts", "64", "--batch-size", "32",
        "--mlp-hidden", "32", "--episode-length", "20", "--no-progress"]


def test_train_runs_resumes_and_refuses_a_mismatched_resume(tmp_path):
    run_dir = tmp_path / "run"
    out = run("train.py", "--approach", "3DDC-D", *TINY, "--run-dir", str(run_dir))
    assert out.returncode == 0, out.stderr
    assert "eval success" in out.stdout and "Failed to import warp" not in out.stdout
    for name in ("config.json", "progress.csv", "episodes.csv", "checkpoints", "tb"):
        assert (run_dir / name).exists()
    # Longer: resume continues from the last checkpoint.
    out = run("train.py", "--resume", str(run_dir), "--total-steps", "384", "--no-progress")
    assert out.returncode == 0, out.stderr
    assert (run_dir / "checkpoints" / "384").is_dir()
    for args, message in ((["--algo", "sac"], "was trained with algo='td3', not 'sac'"),
                          (["--num-envs", "4"], "was trained with num_envs=8, not 4")):
        out = run("train.py", "--resume", str(run_dir), *args)
        assert out.returncode == 2 and message in out.stderr, out.stderr
        assert len(out.stderr.strip().splitlines()) == 1
    out = run("train.py", *TINY, "--run-dir", str(run_dir))
    assert out.returncode == 2 and "already holds a run" in out.stderr


@pytest.mark.parametrize("args, message", [
    (["--resume", "no/such/run"], "run directory not found"),
    (["--approach", "3DDC-D", "--algo", "sac"], "--approach sets --algo and --net"),
    (["--net", "mlp", "--seq-len", "8"], "--seq-len applies to the lstm"),
    (["--batch-size", "100"], "must be a multiple of seq_len"),
    (["--gamma", "nan"], "expected a finite number"),
    (["--episode-length", "0"], "episode_length must be a positive integer"),
])
def test_train_bad_options_are_one_line_and_exit_2(args, message, tmp_path):
    extra = [] if "--resume" in args else ["--run-dir", str(tmp_path / "r")]
    out = run("train.py", *args, *extra)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert not (tmp_path / "r").exists()


def test_resume_of_a_corrupt_run_is_one_line(tmp_path):
    run_dir = tmp_path / "run"
    (run_dir / "checkpoints" / "128").mkdir(parents=True)
    (run_dir / "checkpoints" / "128" / "config").write_text("{not json")
    out = run("train.py", "--resume", str(run_dir))
    assert out.returncode == 2, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "checkpoint" in out.stderr
