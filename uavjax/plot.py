"""Training curves, one line per run.

    python -m uavjax.plot RUN_DIR [RUN_DIR ...] [--out reward.png] [--window 300]
    python -m uavjax.plot RUN_DIR [RUN_DIR ...] --success [--out success.png]

The first is the paper's training figure: the episode reward's moving average over the last
300 training episodes (episodes.csv) against transitions (env steps over all envs). The
second is the periodic deterministic evaluation's success rate (progress.csv) against
wall-clock time.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from uavjax import cli
from uavjax.runlog import read_episodes
from uavjax.training import WINDOW


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last `window` values at each index (fewer at the start)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return values
    cums = np.cumsum(np.insert(values, 0, 0.0))
    idx = np.arange(1, values.size + 1)
    lo = np.maximum(0, idx - window)
    return (cums[idx] - cums[lo]) / (idx - lo)


def label(run_dir: Path) -> str:
    try:
        cfg = json.loads((run_dir / "config.json").read_text())
        return f"{cfg['algo']}-{cfg['net']} s{cfg['scenario']} {cfg['task']} ({run_dir.name})"
    except (OSError, ValueError, KeyError):
        return run_dir.name


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, *plt.subplots(figsize=(7, 4))


def _save(plt, fig, ax, out: Path) -> Path:
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_rewards(run_dirs: list[Path], out: Path, window: int = WINDOW) -> Path:
    plt, fig, ax = _figure()
    for run_dir in run_dirs:
        ep = read_episodes(run_dir)
        ax.plot(ep["step"], moving_average(ep["return"], window), label=label(run_dir))
    ax.set_xlabel("transitions (env steps over all envs)")
    ax.set_ylabel(f"episode reward, moving average of {window}")
    return _save(plt, fig, ax, out)


def plot_success(run_dirs: list[Path], out: Path) -> Path:
    plt, fig, ax = _figure()
    for run_dir in run_dirs:
        with (run_dir / "progress.csv").open() as f:
            rows = list(csv.DictReader(f))
        minutes = [float(r["wall_s"]) / 60 for r in rows]
        ax.plot(minutes, [float(r["eval_success"]) for r in rows], marker=".",
                label=label(run_dir))
    ax.set_xlabel("wall-clock minutes")
    ax.set_ylabel("evaluation success rate")
    ax.set_ylim(-0.02, 1.02)
    return _save(plt, fig, ax, out)


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="python -m uavjax.plot", description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=None,
                        help="PNG path (default reward.png, or success.png with --success)")
    parser.add_argument("--window", type=cli.positive_int, default=WINDOW)
    parser.add_argument("--success", action="store_true",
                        help="evaluation success against wall-clock time instead")
    args = parser.parse_args(argv)
    need = "progress.csv" if args.success else "episodes.csv"
    for run_dir in args.run_dirs:
        if not (run_dir / need).is_file():
            cli.fail(parser.prog, f"no {need} in {run_dir} (not a training run?)")
    if args.success:
        print(plot_success(args.run_dirs, args.out or Path("success.png")))
    else:
        print(plot_rewards(args.run_dirs, args.out or Path("reward.png"), args.window))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
