"""Command lines: bad input is one clear line and exit code 2 (in-process, fast; and through
real subprocesses, so no traceback hides behind `main`); options come from the config
tree (train.py end to end: test_training for one seed, test_seeds for --seeds)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import eval as eval_py
import train as train_py
from benchmarks import bench
from uavjax import checkpoint, cli, configtree, launch, plot
from uavjax.agents.config import TrainConfig, approach_config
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
    (["--scenario", "3"], "invalid choice: '3'"),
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
    (["--net", "mlp", "--seq-len", "8"], "--seq-len and --burn-in apply to the lstm"),
    (["--batch-size", "100"], "must be a multiple of seq_len"),
    (["--xml-path", "/nonexistent.xml"], "MJCF file not found: /nonexistent.xml"),
    (["--xml-path", "README.md"], "malformed MJCF README.md"),
    (["--resume", "README.md"], "run directory not found: README.md"),
    (["--schedule", "sometimes"], "invalid choice: 'sometimes' (choose from none"),
    (["--stop-success", "1.5"], "stop_success must be in (0, 1], got 1.5"),
    (["--stop-evals", "0"], "stop_evals must be a positive integer, got 0"),
    (["--resume", "no/such/run"], "run directory not found"),
    (["--init-from", "no/such/run"], "cannot start from no/such/run: run directory not found"),
    (["--run-dir", "README.md/run"], "README.md is a file, not a folder"),
    (["--seeds", "0,x"], "expected seeds as 0,1,2"),
    (["--seeds", "1,1"], "expected distinct non-negative seeds"),
    (["--seeds", "0,1", "--seed", "3"], "--seed and --seeds: give one or the other"),
    (["--paper", "--algo", "td3"], "--paper sets algo itself"),
    (["--paper", "--approach", "3DDC-D"], "--paper trains every approach"),
    (["--paper", "--no-wind"], "--paper sets env.wind itself"),
])
def test_train_bad_input_is_one_line_and_exit_2(args, message, capsys):
    assert message in one_line_exit_2(train_py.main, args, capsys)


@pytest.mark.parametrize("args, message", [
    (["--trials", "0"], "expected a positive integer"),
    (["--run-dir", "no/such/run"], "run directory not found"),
    ([], "give --run-dir RUN (a trained policy) or --approach bug2, or --paper"),
    (["--approach", "bug2", "--run-dir", "."], "--approach bug2 takes no --run-dir"),
    (["--approach", "ppo", "--run-dir", "."], "invalid choice: 'ppo'"),
    (["--paper", "--choose"], "modes of their own: give one"),
    (["--paper", "--scenario", "1"], "use --scenarios and --tasks"),
    (["--approach", "bug2", "--task", "race"], "invalid choice: 'race'"),
    (["--approach", "bug2", "--runs", "runs"], "--runs goes with --paper"),
    (["--paper", "--runs", "/nonexistent"], "runs folder not found: /nonexistent"),
    (["--approach", "bug2", "--out", "README.md/x"], "README.md is a file, not a folder"),
    (["--paper", "--runs", "docs", "--out", "README.md/x"], "README.md is a file"),
    (["--run-dir", ".", "--last", "3"], "--last goes with --choose"),
    (["--run-dir", ".", "--choose", "--seed", "0"], "would choose on the protocol's own"),
    (["--run-dir", ".", "--choose", "--step", "5"], "--choose takes one --run-dir"),
    (["--choose"], "--choose takes one --run-dir"),
    (["--run-dir", ".", "--choose", "--task", "nav"], "drop --scenario and --task"),
    (["--run-dir", ".", "--choose", "--paper"], "modes of their own: give one"),
    (["--run-dir", ".", "--choose", "--video"], "--video films one evaluation"),
    (["--run-dir", "docs", "--choose"], "no checkpoint in docs"),
    (["--run-dir", ".", "--step", "best"], "expected a checkpoint step or 'chosen', got 'best'"),
    (["--run-dir", ".", "--step", "0"], "expected a checkpoint step or 'chosen', got '0'"),
    (["--held-out", "--run-dir", ".", "--run-dir", "docs", "--step", "5"],
     "--step N picks a checkpoint of one --run-dir"),
    (["--run-dir", "docs", "--step", "chosen"], "no checkpoint chosen in docs"),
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
    from uavjax import eval_modes

    assert eval_modes.PAPER_OUT == Path("runs") / "paper"  # the default is not docs/


def test_single_eval_never_replaces_its_files_without_overwrite(tmp_path, capsys):
    (tmp_path / "3DBUG2-s1-nav-seed0.json").write_text("{}")
    message = one_line_exit_2(eval_py.main, ["--approach", "bug2", "--scenario", "1",
                                             "--out", str(tmp_path)], capsys)
    assert "already holds results (3DBUG2-s1-nav-seed0.json)" in message


@pytest.mark.parametrize("main, args, message", [
    (bench.main, ["env", "--num-envs", "-4"], "expected a positive integer"),
    (bench.main, ["compare", "--b", "--her-ratio 0.5"], "unrecognized arguments: --her-ratio"),
    (bench.main, ["fly"], "invalid choice: 'fly'"),
    (bench.main, ["learner", "--matmul-dtype", "fp8"], "invalid choice: 'fp8'"),
    (bench.main, ["compare", "--b", "--algo xyz"], "invalid choice: 'xyz'"),
    (bench.main, ["compare", "--b", "--batch-size 100"], "must be a multiple of seq_len"),
    (bench.main, ["compare", "--a", "--tau '0.1", "--b", ""], "cannot read the options"),
    (plot.main, ["no/such/run"], "no episodes.csv in no/such/run"),
])
def test_bench_and_plot_bad_input(main, args, message, capsys):
    assert message in one_line_exit_2(main, args, capsys)


def test_time_to_success_reads_the_first_crossing(tmp_path, capsys):
    """benchmarks/time_to_success.py: a run's first evaluation at the success, from its
    progress.csv; --brax times one seed."""
    from benchmarks import time_to_success

    path = tmp_path / "progress.csv"
    assert time_to_success.crossing(path, 0.9) is None  # no file yet
    path.write_text("step,eval_success\n0,0.0\n33600,0.88\n67200,0.91\n100800,0.95\n")
    assert time_to_success.crossing(path, 0.9) == 67200
    assert time_to_success.crossing(path, 0.99) is None
    assert "--brax times one seed" in one_line_exit_2(
        time_to_success.main, ["--brax", "--seeds", "0,1"], capsys)


def test_the_scripts_keep_a_compilation_cache_the_process_set_up(monkeypatch, tmp_path):
    """train.py and eval.py called in a process that has its own cache (the tests', which
    keeps programs of any compile time) leave it as it is."""
    import jax

    before = (jax.config.jax_compilation_cache_dir,
              jax.config.jax_persistent_cache_min_compile_time_secs)
    assert before[0] and before[1] == 0
    monkeypatch.setenv("UAVJAX_JAX_CACHE", str(tmp_path))
    cli.enable_compilation_cache()
    assert (jax.config.jax_compilation_cache_dir,
            jax.config.jax_persistent_cache_min_compile_time_secs) == before


def test_every_config_field_is_an_option_with_its_help_and_default(capsys):
    parser, names = train_py._parser()
    evaluation = {"held_out_worlds", "lidar_bias", "dropout_reads", "stuck_beam",
                  "target_noise_std", "blocked_targets"}  # eval.py's settings
    env_fields = [f"env.{n}" for n in EnvConfig.__dataclass_fields__ if n not in evaluation]
    train_fields = [n for n in TrainConfig.__dataclass_fields__ if n != "env"]
    assert sorted(names) == sorted(train_fields + env_fields)
    text = " ".join(parser.format_help().split())
    for snippet in ("--updates-per-step UPDATES_PER_STEP", "(default 500,000)",
                    "--wind-sigma WIND_SIGMA", "--wind, --no-wind Ornstein-Uhlenbeck wind",
                    "--target-z-range X X",
                    "(default 0.5 4.0)", "0.7 times the top speed",
                    "(default 0.005; 3DDC-D 0.02; 3DDC-S 0.02)",
                    "(default 0.0003; 3DDC-D 0.001; 3DDC-S 0.001)",
                    "(default none; 3DDC-D near-first)"):
        assert snippet in text, snippet
    args = parser.parse_args(["--no-wind", "--scenario", "1", "--batch-size", "64",
                              "--start", "1", "2", "3"])
    cfg = launch.new_config(cli.given_options(args, names))
    assert cfg.batch_size == 64
    assert cfg.env == EnvConfig(scenario=1, wind=False, start=(1.0, 2.0, 3.0))


def test_help_strings_say_what_an_option_does_not_what_it_measured():
    """No help string quotes a measurement (a result belongs in RESULTS.md): no
    percentages of success, transitions to a target, "measured" or "RESULTS.md"."""
    import dataclasses
    import re

    for cls in (TrainConfig, EnvConfig):
        for f in dataclasses.fields(cls):
            text = f.metadata["help"]
            measured = r"measured|RESULTS|BENCHMARKS|\d+ %|median|\d+ seeds|sessions?\b"
            assert not re.search(measured, text), (f.name, text)


def test_docs_options_md_is_generated_from_the_config_tree():
    """docs/options.md is what `python -m uavjax.options` writes now (regenerate it with
    `python -m uavjax.options --out docs/options.md`)."""
    from uavjax import options

    assert (ROOT / "docs" / "options.md").read_text() == options.markdown()


@pytest.mark.parametrize("args, message", [
    (["train.py", "--run-dir", "README.md/x"], "is a file, not a folder"),
    pytest.param(["train.py", "--xml-path", "/nonexistent.xml"],
                 "MJCF file not found: /nonexistent.xml", marks=pytest.mark.slow),
    pytest.param(["train.py", "--xml-path", "pyproject.toml"], "malformed MJCF pyproject.toml",
                 marks=pytest.mark.slow),  # (in-process in the fast tier, above)
    (["eval.py", "--paper", "--runs", "/nonexistent"], "runs folder not found"),
])
def test_scripts_exit_2_without_a_traceback(args, message):
    out = run(*args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr


def as_options(cfg: TrainConfig) -> list[str]:
    """The train.py options that give `cfg` exactly (its fields that differ from the preset
    of its algo and net, so that train.py runs the program that `cfg` compiles)."""
    out = ["--algo", cfg.algo, "--net", cfg.net]
    for name, _, value in diff(approach_config(algo=cfg.algo, net=cfg.net), cfg):
        name = name.split(".")[-1]
        if isinstance(value, bool):
            out.append(configtree.flag(name if value else "no_" + name))
        elif value is None or value == ():
            out += [configtree.flag(name), "none"]
        else:
            out += [configtree.flag(name),
                    *map(str, value if isinstance(value, tuple) else [value])]
    return out


def test_train_paper_skips_finished_seeds_and_resumes_unfinished_ones(tmp_path, capsys,
                                                                      monkeypatch):
    from uavjax.agents.config import PAPER_BUDGETS

    root = tmp_path / "sweep"
    # seed 0 of 3DDC-D scenario 2 finished, seed 1 stopped half-way, seed 2 never started.
    steps = {("3DDC-D-s2", "seed0"): PAPER_BUDGETS[("3DDC-D", 2)],
             ("3DDC-D-s2", "seed1"): 100_000}
    monkeypatch.setattr(checkpoint, "latest_step",
                        lambda d: steps.get((Path(d).parent.name, Path(d).name)))
    from uavjax.agents.config import approach_config
    started = approach_config("3DDC-D", total_steps=2_000_000, num_envs=32, seed=1,
                              env=EnvConfig(scenario=2))
    monkeypatch.setattr(checkpoint, "read_config", lambda d: started)
    calls = []
    monkeypatch.setattr(launch, "execute", lambda job, *_: (calls.append((
        job.where.name, job.run.config.algo, job.run.config.net,
        job.run.config.env.scenario, job.run.config.total_steps, tuple(job.run.seeds),
        job.run.resume_step is not None, job.run.config.num_envs)) or 0))
    assert train_py.main(["--paper", "--seeds", "0,1,2", "--run-dir", str(root),
                          "--num-envs", "32"]) == 0
    assert len(calls) == len(PAPER_BUDGETS) + 1
    dc = [c for c in calls if c[0] == "3DDC-D-s2"]
    assert dc == [("3DDC-D-s2", "td3", "lstm", 2, 2_000_000, (1,), True, 32),
                  ("3DDC-D-s2", "td3", "lstm", 2, 2_000_000, (2,), False, 32)]
    assert ("3DNDRL-S-s1", "sac", "mlp", 1, 600_000, (0, 1, 2), False, 32) in calls
    assert "3DDC-D scenario 2, 2,000,000 steps: done [0], resume [1], new [2]" in \
        capsys.readouterr().out
    # A sweep resumes with the options it was started with.
    assert "was trained with num_envs=32, not 16" in one_line_exit_2(
        train_py.main, ["--paper", "--seeds", "0,1,2", "--run-dir", str(root),
                        "--num-envs", "16"], capsys)


@pytest.mark.parametrize("signum, how, code", [(signal.SIGTERM, "terminated (SIGTERM)", 143),
                                                (signal.SIGINT, "interrupted", 130)])
def test_a_stopped_run_says_how_to_continue(signum, how, code, tmp_path, capsys, monkeypatch,
                                            request):
    from uavjax import training

    def stopped(*args, **kw):  # the signal, as `kill` or a scheduler sends it, mid-training
        os.kill(os.getpid(), signum)
        time.sleep(5)
        raise AssertionError("the signal did not stop the run")

    monkeypatch.setattr(training, "execute", stopped)
    # Ctrl-C's KeyboardInterrupt, also where the tests run in the background (whose shell
    # starts them with SIGINT ignored).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    request.addfinalizer(lambda: signal.signal(signal.SIGINT, previous))
    before = signal.getsignal(signal.SIGTERM)
    run_dir = tmp_path / "run"
    assert train_py.main(["--algo", "td3", "--run-dir", str(run_dir), "--no-progress"]) == code
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"train.py: {how}; continue with: python train.py --resume {run_dir}")
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is train.py's only inside


def test_a_sigterm_inside_a_finaliser_stops_quietly(tmp_path, capsys, monkeypatch):
    from uavjax import training

    class Finaliser:  # as jax's gc callback: Python ignores what a finaliser raises
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)

    def stopped(*args, **kw):
        Finaliser()  # collected at once; the handler's raise lands in its __del__ and is lost
        assert training.STOP.is_set()
        raise training.Stopped  # as the loop does before its next chunk

    monkeypatch.setattr(training, "execute", stopped)
    monkeypatch.setattr(sys, "unraisablehook", sys.__unraisablehook__)  # Python's, not pytest's
    run_dir = tmp_path / "run"
    assert train_py.main(["--algo", "td3", "--run-dir", str(run_dir), "--no-progress"]) == 143
    # No "Exception ignored in ... Stopped" traceback before the one line that says what next.
    assert capsys.readouterr().err.strip().splitlines() == [
        f"train.py: terminated (SIGTERM); continue with: python train.py --resume {run_dir}"]
    assert sys.unraisablehook is sys.__unraisablehook__


def test_a_stopped_sweep_says_to_run_the_sweep_again(tmp_path, capsys, monkeypatch):
    from uavjax import training

    def stopped(*args, **kw):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
        raise AssertionError("the signal did not stop the sweep")

    monkeypatch.setattr(training, "execute", stopped)
    argv = ["--paper", "--seeds", "0,1", "--run-dir", str(tmp_path / "my sweep"),
            "--no-progress"]
    assert train_py.main(argv) == 143
    # The whole sweep's command, not the one group's --resume (which would stop after it).
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "train.py: terminated (SIGTERM); continue with: python train.py --paper --seeds 0,1 "
        f"--run-dir '{tmp_path / 'my sweep'}' --no-progress")


@pytest.mark.parametrize("dtype, native, warns", [
    ("bfloat16", False, True), ("bfloat16", True, False), ("float32", False, False)])
def test_train_warns_of_bfloat16_on_a_cpu_without_it(dtype, native, warns, tmp_path, capsys,
                                                      monkeypatch):
    from uavjax import training
    from uavjax.agents import networks

    monkeypatch.setattr(networks, "native_bfloat16", lambda cpuinfo=None: native)
    monkeypatch.setattr(training, "execute", lambda *a, **kw: [{
        "step": 0, "eval_success": 0.0, "eval_collision": 0.0, "eval_timeout": 1.0}])
    assert train_py.main(["--algo", "sac", "--matmul-dtype", dtype, "--run-dir",
                          str(tmp_path / "run"), "--no-progress"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    if warns:  # one line, before training starts
        assert len(err) == 1 and err[0].startswith(
            "train.py: warning: this CPU has no native bfloat16 arithmetic")
    else:
        assert err == []


def test_init_from_takes_the_sources_algorithm_and_widths(tmp_path, capsys, monkeypatch):
    import dataclasses

    import numpy as np

    from stub_env import TINY
    from uavjax import training

    source = tmp_path / "source"  # a checkpoint's config is all that train.py reads of it
    checkpoint.save(source, 256, {"unused": np.zeros(1)}, {"unused": np.zeros(1)},
                    dataclasses.replace(TINY, algo="sac"))
    configs = []

    def execute(run, *args, **kw):  # the config train.py builds; no second training
        configs.append(run.config)
        return [dict.fromkeys(("step", "eval_success", "eval_collision", "eval_timeout"), 0)]

    monkeypatch.setattr(training, "execute", execute)
    argv = ["--init-from", str(source), "--run-dir", str(tmp_path / "tuned"), "--no-progress"]
    assert train_py.main(argv) == 0
    (config,) = configs
    assert (config.algo, config.net, config.mlp_hidden, config.lstm_size) == ("sac", "lstm", 32,
                                                                            32)
    assert config.seq_len == 8 and config.init_from == str(source)
    assert (config.tau, config.critic_lr) == (0.02, 1e-3)  # 3DDC-S's preset, as for --algo sac
    # An option given that the source does not have is refused as before, with the flag.
    assert "was trained with algo='sac', not 'td3' (give --algo sac)" in one_line_exit_2(
        train_py.main, argv + ["--algo", "td3"], capsys)


def test_resume_of_a_corrupt_run_is_one_line(tmp_path, capsys):
    run_dir = tmp_path / "run"
    (run_dir / "checkpoints" / "128").mkdir(parents=True)
    (run_dir / "checkpoints" / "128" / "config").write_text("{not json")
    assert "checkpoint" in one_line_exit_2(train_py.main, ["--resume", str(run_dir)], capsys)
