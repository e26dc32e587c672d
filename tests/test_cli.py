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
    (["-m", "uavjax.bench", "env", "--num-envs", "-4"], "expected a positive integer"),
    (["-m", "uavjax.bench", "fly"], "invalid choice: 'fly'"),
])
def test_bad_input_is_one_line_and_exit_2(args, message):
    out = run(*args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_train_says_plainly_that_learners_are_missing():
    out = run("train.py", "--approach", "3DDC-D", "--scenario", "1")
    assert out.returncode == 1
    assert "not implemented yet" in out.stdout and "nothing was trained" in out.stdout
    assert "Failed to import warp" not in out.stdout
