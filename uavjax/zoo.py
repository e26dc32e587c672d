"""The trained agents that ship with uavjax (the repository's policies/ folder, installed as
`uavjax.policies`), each by name: `load_policy("3DDC-D-s2")`, `eval.py --policy NAME`,
`python -m uavjax.export NAME`, `train.py --init-from NAME`.

    python -m uavjax.zoo list                      # the names, what each is, its figures
    python -m uavjax.zoo check [NAME ...]          # fly each on its manifest's trials, compare
    python -m uavjax.zoo check --update [NAME ...] # record what this machine flies instead
    python -m uavjax.zoo rebuild NAME [--run-dir DIR]   # retrain it with its manifest's commands
    python -m uavjax.zoo add RUN_DIR NAME --command "python train.py ..." [--step N]

A shipped agent is a run directory in miniature, `policies/<NAME>/`: its `config.json`, one
orbax checkpoint holding the actor's parameters and the config only (no critics, optimiser
states or replay buffer), and its ONNX model `policy.onnx` (uavjax.export). Everything that
reads a run's policy reads it. `policies/manifest.json` has an entry per agent: approach,
scenario, task, world family, the training command, seed, transitions, commit, CPU, the
config, the files' SHA-256, and the evaluations it produced (`eval.py`'s protocol: the
trials, their seed, success, collision and time-out rates, mean time) with the commit and
CPU that flew them (`evaluated`), which `check` flies again: on that CPU at that code the
same numbers, digit for digit. Another CPU, or a change of the evaluation's compiled code,
may round a few trials otherwise; `check --update` then records what is flown now.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.resources
import json
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from uavjax import checkpoint
from uavjax.errors import UsageError


def _root() -> Path:
    """The folder of the shipped agents: the checkout's top-level policies/ (editable
    installs, source checkouts), else the installed package's data (uavjax.policies)."""
    repo = Path(__file__).resolve().parents[1] / "policies"
    if (repo / "__init__.py").exists():
        return repo
    return Path(str(importlib.resources.files("uavjax.policies")))


ROOT = _root()
MANIFEST = ROOT / "manifest.json"
ONNX = "policy.onnx"
# The settings an entry's evaluations fly: label -> EnvConfig fields, on top of the agent's
# own scenario (a random-world agent's own: the held-out worlds). "guard" is the regression
# guard's (tests/test_zoo.py): navigation on the first trials.
SETTINGS = {"nav": {"task": "nav"}, "waypoint": {"task": "waypoint"}, "guard": {"task": "nav"},
            "nav-s2": {"scenario": 2, "task": "nav"},
            "waypoint-s2": {"scenario": 2, "task": "waypoint"}}
# What `add` records: (setting, trials, trial seed), the protocol's 100 trials of seed 0;
# with the waypoint mission (`--waypoints`), in the agent's scenario or, for a random-world
# agent, scenario 2's navigation and mission besides its held-out worlds.
EVALUATIONS = (("nav", 100, 0), ("guard", 20, 0))
WAYPOINTS = (("waypoint", 100, 0),)
RANDOM_WAYPOINTS = (("nav-s2", 100, 0), ("waypoint-s2", 100, 0))


def manifest() -> dict[str, dict[str, Any]]:
    """{name: entry} of the shipped agents (empty where none ship)."""
    if not MANIFEST.exists():
        return {}
    try:
        return json.loads(MANIFEST.read_text())["policies"]
    except (ValueError, KeyError, TypeError) as err:
        raise UsageError(f"{MANIFEST} is malformed ({err})") from None


def names() -> list[str]:
    return list(manifest())


def paper_names() -> list[str]:
    """The shipped agents of the paper's sweep: each named <approach>-s<scenario>."""
    return [n for n, e in manifest().items() if n == f"{e['approach']}-s{e['scenario']}"]


def is_shipped(path: str | Path) -> bool:
    """Whether `path` is a shipped agent's folder."""
    try:
        return Path(path).resolve().parent == ROOT
    except OSError:
        return False


def shown(run_dir: str | Path) -> str:
    """How tables and progress lines name a run: a shipped agent by its name, any other
    run by its path as given."""
    return Path(run_dir).name if is_shipped(run_dir) else str(run_dir)


def resolve(source: str | Path) -> Path:
    """A run directory as given, or the folder of the shipped agent of that name; a
    one-line CheckpointError naming the shipped agents where it is neither."""
    path = Path(source)
    if path.is_dir():
        return path
    entries = manifest()
    if str(source) in entries:
        return ROOT / str(source)
    shipped = ", ".join(entries) or "none"
    raise checkpoint.CheckpointError(f"run directory not found: {source} (nor is it the "
                                     f"name of a shipped policy: {shipped})")


def entry(name: str) -> dict[str, Any]:
    entries = manifest()
    if name not in entries:
        raise UsageError(f"unknown policy {name!r}: the shipped are "
                         f"{', '.join(entries) or 'none'}")
    return entries[name]


def eval_dir(run_dir: Path) -> Path:
    """Where an evaluation of `run_dir` writes by default: its eval/ folder, or for a
    shipped agent runs/<NAME>/eval (the package's folder stays as shipped)."""
    return Path("runs") / run_dir.name / "eval" if is_shipped(run_dir) else run_dir / "eval"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def files(name: str) -> dict[str, str]:
    """{path relative to the agent's folder: SHA-256} of every file it ships."""
    folder = ROOT / name
    return {str(p.relative_to(folder)): sha256(p)
            for p in sorted(folder.rglob("*")) if p.is_file()}


# check ----------------------------------------------------------------------------------
def evaluate(name: str, setting: str, trials: int, seed: int) -> dict[str, float]:
    """The figures of the shipped agent `name` on `setting` (SETTINGS) of its scenario:
    `trials` paper trials of trial seed `seed`."""
    from uavjax import eval_modes, protocol
    from uavjax.policy import load_policy

    policy = load_policy(ROOT / name)
    env = eval_modes.make_env({"scenario": policy.config.env.scenario} | SETTINGS[setting])
    return figures(protocol.evaluate(env, trials, seed, policy, ROOT / name))


def figures(result) -> dict[str, float]:
    """The manifest's figures of a protocol.Result."""
    return {k: round(float(result.metrics[k]), 4)
            for k in ("success", "collision", "timeout", "time_all", "waypoint_pct")}


def check(selected: list[str] | None = None, update: bool = False) -> list[str]:
    """Fly each shipped agent (or those `selected`) on its manifest's evaluations and its
    files against their hashes; returns the differences (empty: all as shipped). With
    `update`, the figures flown replace the manifest's (with this commit and CPU as
    `evaluated`) and only the files' differences are returned."""
    problems = []
    specs = {name: entry(name) for name in selected or names()}  # unknown names: before any
    for name, spec in specs.items():
        for rel, digest in spec["files"].items():
            path = ROOT / name / rel
            if not path.is_file() or sha256(path) != digest:
                problems.append(f"{name}: {rel} is missing or differs from its SHA-256")
        flown = []
        for ev in spec["evaluations"]:
            got = evaluate(name, ev["setting"], ev["trials"], ev["seed"])
            want = {k: ev[k] for k in got}
            worlds = (" (held-out worlds)" if spec["worlds"] == "random"
                      and "scenario" not in SETTINGS[ev["setting"]] else "")
            line = (f"{name}, {ev['setting']}{worlds}, {ev['trials']} trials of seed "
                    f"{ev['seed']}: success {got['success']:.2f} (manifest "
                    f"{want['success']:.2f})")
            print(line, flush=True)
            if got != want and not update:
                problems.append(f"{name}, {ev['setting']}: {got} where the manifest has "
                                f"{want}")
            flown.append(ev | got)
        if update:
            _write_manifest(manifest() | {name: spec | {"evaluations": flown,
                                                        "evaluated": _evaluated()}})
    return problems


def _evaluated() -> dict[str, str]:
    return {"commit": _commit(), "cpu": _cpu()}


def _write_manifest(entries: dict[str, Any]) -> None:
    tmp = MANIFEST.with_suffix(".tmp")
    tmp.write_text(json.dumps({"policies": entries}, indent=1) + "\n")
    tmp.replace(MANIFEST)  # atomic: the manifest is the old one or the new one


# add ------------------------------------------------------------------------------------
def add(run_dir: Path, name: str, command: str, step: int | None = None,
        evaluations: tuple[tuple[str, int, int], ...] | None = None, waypoints: bool = False,
        overwrite: bool = False) -> dict[str, Any]:
    """Ship the actor of `run_dir`'s checkpoint `step` (default its latest) as `name`:
    write policies/<name>/ (config.json, the actor-only checkpoint, policy.onnx), fly its
    `evaluations` ((setting, trials, trial seed), ...; default EVALUATIONS, and with
    `waypoints` the waypoint mission's) and record its manifest entry. `command` is what
    trained it: train.py commands joined by " && " where a run fine-tunes an earlier one
    (`rebuild_commands`)."""
    import orbax.checkpoint as ocp

    from uavjax import export
    from uavjax.agents.config import approach_of
    from uavjax.policy import load_policy
    from uavjax.runlog import last_progress_row

    folder = ROOT / name
    if (name in manifest() or folder.exists()) and not overwrite:
        raise UsageError(f"{name} is shipped already ({folder}); pass --overwrite to "
                         "replace it")
    stages(command)  # a command that `rebuild` could not run: UsageError, nothing written
    policy = load_policy(run_dir, step)
    if evaluations is None:
        evaluations = evaluations_for(policy.config.env.scenario, waypoints)
    if folder.exists():
        import shutil

        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    checkpoint.write_config_json(folder, policy.config)
    options = ocp.CheckpointManagerOptions(max_to_keep=None, create=True)
    with ocp.CheckpointManager((folder / "checkpoints").absolute(), options=options) as mngr:
        mngr.save(policy.step, args=ocp.args.Composite(
            policy=ocp.args.StandardSave(policy.params),
            config=ocp.args.JsonSave(policy.config.to_json())))
        mngr.wait_until_finished()
    export.export(folder, folder / ONNX)
    cfg = policy.config
    row = last_progress_row(run_dir)
    spec = {
        "approach": approach_of(cfg), "algo": cfg.algo, "net": cfg.net,
        "scenario": cfg.env.scenario, "task": cfg.env.task,
        "worlds": "random" if cfg.env.scenario == "random" else f"scenario {cfg.env.scenario}",
        "command": command, "seed": cfg.seed, "transitions": policy.step,
        "train_eval_success": row.get("eval_success"), "train_wall_s": row.get("wall_s"),
        "stopped": row.get("stopped"), "commit": _commit(), "cpu": _cpu(),
        "config": cfg.to_json(), "files": files(name), "evaluations": [],
    }
    for setting, trials, seed in evaluations:
        spec["evaluations"].append({"setting": setting, "trials": trials, "seed": seed}
                                   | evaluate(name, setting, trials, seed))
    spec["evaluated"] = _evaluated()
    _write_manifest(manifest() | {name: spec})
    return spec


def evaluations_for(scenario: int | str, waypoints: bool) -> tuple[tuple[str, int, int], ...]:
    """What `add` records by default for an agent of `scenario`: EVALUATIONS, and with
    `waypoints` the waypoint mission's (a random-world agent's: scenario 2's navigation and
    mission)."""
    if not waypoints:
        return EVALUATIONS
    return EVALUATIONS + (RANDOM_WAYPOINTS if scenario == "random" else WAYPOINTS)


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                              capture_output=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _cpu() -> str:
    """The CPU's model name, with its family and model where they are known (two kinds of
    AMD EPYC share the name)."""
    try:
        info = dict(line.split(":", 1) for line in Path("/proc/cpuinfo").read_text()
                    .split("\n\n")[0].splitlines() if ":" in line)
        info = {k.strip(): v.strip() for k, v in info.items()}
        if "model name" in info:
            return (f"{info['model name']} (family {info.get('cpu family', '?')}, model "
                    f"{info.get('model', '?')})")
    except OSError:
        pass
    return platform.processor() or "unknown"


# rebuild --------------------------------------------------------------------------------
def stages(command: str) -> list[list[str]]:
    """The train.py commands (words after `python train.py`) of a manifest's command: one,
    or several joined by " && ", each but the last with its --run-dir, which a later one's
    --init-from may name. UsageError where it is not that."""
    parts = [shlex.split(part) for part in command.split("&&")]
    for words in parts:
        if words[:2] != ["python", "train.py"]:
            raise UsageError(f"not a train.py command: {shlex.join(words)!r}")
    for words in parts[:-1]:
        if "--run-dir" not in words[:-1]:
            raise UsageError(f"{shlex.join(words)!r} is followed by another command but "
                             "has no --run-dir for it to start from")
    return [words[2:] for words in parts]


def rebuild_commands(name: str, run_dir: Path | None = None) -> list[list[str]]:
    """The training commands of the shipped agent `name` (its manifest's), the last into
    `run_dir` (default runs/rebuild-<NAME>), each earlier one into <run_dir>-<the name of
    its own --run-dir>, where the later ones' --init-from then point."""
    run_dir = run_dir or Path("runs") / f"rebuild-{name}"
    parts = stages(entry(name)["command"])
    moved: dict[str, str] = {}  # an earlier stage's --run-dir -> where it is rebuilt
    commands = []
    for i, words in enumerate(parts):
        words, target = list(words), str(run_dir)
        if "--run-dir" in words[:-1]:
            k = words.index("--run-dir")
            original = words[k + 1]
            del words[k:k + 2]
            if i < len(parts) - 1:
                target = str(run_dir.with_name(f"{run_dir.name}-{Path(original).name}"))
                moved[original] = target
        words = [moved.get(w, w) if k and words[k - 1] == "--init-from" else w
                 for k, w in enumerate(words)]
        commands.append([sys.executable, str(Path(__file__).resolve().parents[1] / "train.py"),
                         *words, "--run-dir", target])
    return commands


def main(argv: list[str] | None = None) -> int:
    from uavjax import cli

    parser = cli.Parser(prog="python -m uavjax.zoo", description=__doc__.splitlines()[0],
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("list", help="the shipped agents and their figures")
    p_check = sub.add_parser("check", help="fly the shipped agents on their manifest's trials")
    p_check.add_argument("names", nargs="*", help="default all")
    p_check.add_argument("--update", action="store_true",
                         help="record the figures flown here in the manifest instead of "
                              "comparing (after a change that rounds the flights otherwise)")
    p_rebuild = sub.add_parser("rebuild", help="retrain a shipped agent from its manifest")
    p_rebuild.add_argument("name")
    p_rebuild.add_argument("--run-dir", type=Path, default=None,
                           help="default runs/rebuild-<NAME>")
    p_add = sub.add_parser("add", help="ship a run's actor under a name")
    p_add.add_argument("run_dir", type=Path)
    p_add.add_argument("name")
    p_add.add_argument("--command", required=True, help="the command that trained it")
    p_add.add_argument("--step", type=cli.positive_int, default=None,
                       help="its checkpoint (default the latest)")
    p_add.add_argument("--waypoints", action="store_true",
                       help="record the waypoint mission's 100 trials too (a random-world "
                            "agent: scenario 2's mission and navigation)")
    p_add.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    if args.what == "list":
        for name, spec in cli.run(parser.prog, manifest).items():
            shown = "; ".join(f"{e['setting']} {e['success']:.2f}" for e in spec["evaluations"])
            print(f"{name}: {spec['approach']}, {spec['worlds']}, {spec['task']}, seed "
                  f"{spec['seed']}, {spec['transitions']:,} transitions; success {shown}")
        return 0
    if args.what == "rebuild":
        commands = cli.run(parser.prog, rebuild_commands, args.name, args.run_dir)
        for command in commands:
            print(f"rebuild: {shlex.join(command)}", flush=True)
            code = subprocess.call(command)
            if code:
                return code
        step, rebuilt = entry(args.name)["transitions"], commands[-1][-1]
        print(f"rebuilt {args.name}: the shipped agent is checkpoint {step} of {rebuilt} "
              f"(eval.py --run-dir {rebuilt} --step {step})")
        return 0
    cli.enable_compilation_cache()
    if args.what == "check":
        problems = cli.run(parser.prog, check, args.names, args.update)
        for line in problems:
            print(f"differs: {line}")
        print(f"{len(problems)} differences" if problems else "manifest updated"
              if args.update else "all as shipped")
        return 1 if problems else 0
    if not args.run_dir.is_dir():
        cli.fail(parser.prog, f"run directory not found: {args.run_dir}")
    spec = cli.run(parser.prog, add, args.run_dir, args.name, args.command, args.step,
                   None, args.waypoints, args.overwrite)
    print(f"shipped {args.name}: {json.dumps(spec['evaluations'])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
