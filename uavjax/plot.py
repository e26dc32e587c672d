"""Training reward moving average (the paper's training figure), one line per run.

    python -m uavjax.plot RUN_DIR [RUN_DIR ...] [--out docs/reward.png] [--window 300]

Reads each run's episodes.csv; the x axis is transitions (env steps over all envs).
"""

from __future__ import annotations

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


def plot_rewards(run_dirs: list[Path], out: Path, window: int = WINDOW) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for run_dir in run_dirs:
        ep = read_episodes(run_dir)
        ax.plot(ep["step"], moving_average(ep["return"], window), label=label(run_dir))
    ax.set_xlabel("transitions (env steps over all envs)")
    ax.set_ylabel(f"episode reward, moving average of {window}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="python -m uavjax.plot", description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("reward.png"))
    parser.add_argument("--window", type=cli.positive_int, default=WINDOW)
    args = parser.parse_args(argv)
    for run_dir in args.run_dirs:
        if not (run_dir / "episodes.csv").is_file():
            cli.fail(parser.prog, f"no episodes.csv in {run_dir} (not a training run?)")
    print(plot_rewards(args.run_dirs, args.out, args.window))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
