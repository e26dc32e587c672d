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

from uavjax.runlog import WINDOW, read_episodes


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
        env = cfg.get("env", cfg)  # flat in runs written before the config tree
        return f"{cfg['algo']}-{cfg['net']} s{env['scenario']} {env['task']} ({run_dir.name})"
    except (OSError, ValueError, KeyError):
        return run_dir.name


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, out: Path, dpi: int = 120) -> Path:
    """Write a figure to `out` (creating its folder) and close it."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    _pyplot().close(fig)
    return out


def _curves(ax):
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.figure.tight_layout()
    return ax.figure


def reward_figure(run_dirs: list[Path], window: int = WINDOW):
    """The paper's training figure: one moving-average line per run."""
    fig, ax = _pyplot().subplots(figsize=(7, 4))
    for run_dir in run_dirs:
        ep = read_episodes(run_dir)
        ax.plot(ep["step"], moving_average(ep["return"], window), label=label(run_dir))
    ax.set_xlabel("transitions (env steps over all envs)")
    ax.set_ylabel(f"episode reward, moving average of {window}")
    return _curves(ax)


def plot_rewards(run_dirs: list[Path], out: Path, window: int = WINDOW) -> Path:
    return save(reward_figure(run_dirs, window), out)


def plot_success(run_dirs: list[Path], out: Path) -> Path:
    return save(success_figure(run_dirs), out)


def success_figure(run_dirs: list[Path]):
    """Evaluation success against wall-clock minutes, one line per run."""
    fig, ax = _pyplot().subplots(figsize=(7, 4))
    for run_dir in run_dirs:
        with (run_dir / "progress.csv").open() as f:
            rows = list(csv.DictReader(f))
        minutes = [float(r["wall_s"]) / 60 for r in rows]
        ax.plot(minutes, [float(r["eval_success"]) for r in rows], marker=".",
                label=label(run_dir))
    ax.set_xlabel("wall-clock minutes")
    ax.set_ylabel("evaluation success rate")
    ax.set_ylim(-0.02, 1.02)
    return _curves(ax)


ARENA = 4.9  # interior half width of the arena (mjcf/arena.xml)
OUTCOME_COLOURS = (("success", "tab:green"), ("collision", "tab:red"), ("timeout", "tab:orange"))


def plot_trajectories(panels: list[tuple[str, object]], env_config, out: Path) -> Path:
    """The trajectory figure; in random worlds one map per trial (`world_figure`)."""
    if panels and panels[0][1].layout is not None:
        return save(world_figure(panels, env_config), out, dpi=90)
    return save(trajectory_figure(panels, env_config), out, dpi=90)


def draw_obstacles(ax, layout, k: int, colour: str = "0.5") -> None:
    """Trial k's obstacles seen from above: pillars as discs, boxes as squares."""
    from uavjax.envs import worlds

    theta = np.linspace(0, 2 * np.pi, 40)
    xy, size = np.asarray(layout.xy[k]), np.asarray(layout.size[k])
    for i in np.flatnonzero(np.asarray(layout.active[k])):
        (cx, cy), r = xy[i], size[i]
        if worlds.is_box()[i]:
            ax.fill(cx + r * np.array([-1, 1, 1, -1]), cy + r * np.array([-1, -1, 1, 1]),
                    color=colour, alpha=0.6)
        else:
            ax.fill(cx + r * np.cos(theta), cy + r * np.sin(theta), color=colour, alpha=0.6)


def world_figure(panels: list[tuple[str, object]], env_config, trials: int = 4):
    """Random worlds: the first `trials` trials (rows) of every approach (columns) seen
    from above, each with its own obstacles, path (coloured by outcome), start and target."""
    from uavjax.envs import worlds

    plt = _pyplot()
    cols = len(panels)
    rows = min(trials, len(np.asarray(panels[0][1].success)))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * ARENA
    for c, (title, stats) in enumerate(panels):
        path = np.asarray(stats.path)
        for k in range(rows):
            ax = axes[k, c]
            ax.plot(sq[:, 0], sq[:, 1], color="0.3", lw=1.0)
            draw_obstacles(ax, stats.layout, k)
            outcome = next((colour for key, colour in OUTCOME_COLOURS
                            if np.asarray(getattr(stats, key))[k] > 0), "k")
            p = path[:, k]
            p = p[np.isfinite(p[:, 0])]
            ax.plot(p[:, 0], p[:, 1], color=outcome, lw=1.0)
            ax.scatter(p[0, 0], p[0, 1], marker="o", color="tab:blue", s=20, zorder=3)
            ax.scatter(*np.asarray(stats.target)[k, :2], marker="x", color="k", s=25)
            n = int(worlds.count(stats.layout)[k])
            world = int(np.asarray(stats.layout.world)[k])
            ax.set_title((f"{title}\n" if k == 0 else "") + f"world {world}, {n} obstacles",
                         fontsize=8)
            ax.set(xlim=(-5.2, 5.2), ylim=(-5.2, 5.2), xticks=[], yticks=[])
            ax.set_aspect("equal")
    _outcome_legend(plt, fig, cols, "target", bottom=0.05)
    return fig


def wilson_interval(p: np.ndarray, n: np.ndarray, z: float = 1.96
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The Wilson score interval (95 % at z = 1.96) of success rates `p` over `n` trials
    each: (low, high), which always hold `p` (where p is 0 or 1 rounding would put a bound
    a hair past it)."""
    p, n = np.asarray(p, float), np.asarray(n, float)
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return np.minimum(centre - half, p), np.maximum(centre + half, p)


def plot_obstacle_success(results: list, out: Path) -> Path:
    """Success against the obstacle count of the world, one line per approach (the
    `success_by_obstacles` of each evaluation's metrics), with 95 % Wilson intervals."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for i, r in enumerate(results):
        by = r.metrics["success_by_obstacles"]
        n = r.metrics["trials_by_obstacles"]
        ks = sorted(by)
        p = np.array([by[k] for k in ks])
        low, high = wilson_interval(p, np.array([n[k] for k in ks]))
        shift = 0.1 * (i - (len(results) - 1) / 2)  # side by side, not on top
        ax.errorbar(np.asarray(ks) + shift, p, yerr=[p - low, high - p],
                    marker="o", capsize=3, label=f"{r.label} ({100 * r.metrics['success']:.0f} %)")
    ax.set(xlabel="obstacles in the world", ylabel="success", ylim=(-0.02, 1.02))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"held-out random worlds, {results[0].trials} trials", fontsize=9)
    fig.tight_layout()
    return save(fig, out)


def plot_robustness(rows: list[dict], factors: tuple[str, ...], units: dict[str, str],
                    out: Path) -> Path:
    """eval.py --robustness: success against each factor (a panel each, side by side), one
    curve per run with its 95 % Wilson band."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(factors), figsize=(3.4 * len(factors), 3.2),
                             squeeze=False, sharey=True)
    for ax, factor in zip(axes[0], factors):
        mine = [r for r in rows if r["factor"] == factor]
        for label in dict.fromkeys(r["label"] for r in mine):
            pts = sorted((r["value"], r["success"], r["success_low"], r["success_high"])
                         for r in mine if r["label"] == label)
            x, p, low, high = (np.array(v) for v in zip(*pts))
            ax.plot(x, p, marker="o", label=label)
            ax.fill_between(x, low, high, alpha=0.15)
        unit = f" ({units[factor]})" if units.get(factor) else ""
        ax.set(xlabel=factor + unit, ylim=(-0.02, 1.02))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    return save(fig, out)


def trajectory_figure(panels: list[tuple[str, object]], env_config):
    """The paper's trajectory figures: per panel (title, EpisodeStats with paths) the trials
    in 3-D (top row) and seen from above (bottom row), coloured by outcome, with the arena,
    the risers (scenario 2), the start and the targets."""
    plt = _pyplot()
    from uavjax.envs.config import RISER_CENTRES, RISER_RADIUS, WAYPOINTS

    cols = len(panels)
    fig = plt.figure(figsize=(3.6 * cols, 7.2))
    theta = np.linspace(0, 2 * np.pi, 40)
    z_top = env_config.max_altitude
    for c, (title, stats) in enumerate(panels):
        ax3 = fig.add_subplot(2, cols, c + 1, projection="3d")
        ax2 = fig.add_subplot(2, cols, cols + c + 1)
        path = np.asarray(stats.path)
        for key, colour in OUTCOME_COLOURS:
            for i in np.flatnonzero(np.asarray(getattr(stats, key)) > 0):
                p = path[:, i]
                p = p[np.isfinite(p[:, 0])]
                ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=colour, lw=0.5, alpha=0.6)
                ax2.plot(p[:, 0], p[:, 1], color=colour, lw=0.5, alpha=0.6)
        # Arena: the floor square and the ceiling limit in 3-D, the walls from above.
        sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * ARENA
        for z in (0.0, z_top):
            ax3.plot(sq[:, 0], sq[:, 1], z, color="0.6", lw=0.6)
        ax2.plot(sq[:, 0], sq[:, 1], color="0.3", lw=1.0)
        if env_config.scenario == 2:
            for cx, cy in RISER_CENTRES:
                x, y = cx + RISER_RADIUS * np.cos(theta), cy + RISER_RADIUS * np.sin(theta)
                zz = np.array([0.0, z_top])
                ax3.plot_surface(np.tile(x, (2, 1)), np.tile(y, (2, 1)),
                                 np.repeat(zz[:, None], x.size, 1), color="0.5", alpha=0.35)
                ax2.fill(x, y, color="0.5", alpha=0.6)
        start = env_config.start
        if env_config.task == "waypoint":
            targets = np.asarray(WAYPOINTS[env_config.scenario])
            ax2.plot(targets[:, 0], targets[:, 1], "k--", lw=0.6)
            for k, (x, y, _) in enumerate(targets):
                ax2.annotate(str(k + 1), (x, y), fontsize=7, xytext=(3, 3),
                             textcoords="offset points")
        else:
            targets = np.asarray(stats.target)
        ax3.scatter(*targets.T, marker="x", color="k", s=10)
        ax2.scatter(targets[:, 0], targets[:, 1], marker="x", color="k", s=10, lw=0.8)
        ax3.scatter(*start, marker="o", color="tab:blue", s=25)
        ax2.scatter(start[0], start[1], marker="o", color="tab:blue", s=25, zorder=3)
        ax3.set(xlim=(-5, 5), ylim=(-5, 5), zlim=(0, 5), xlabel="x", ylabel="y", zlabel="z")
        ax3.set_title(title, fontsize=9)
        ax2.set(xlim=(-5.2, 5.2), ylim=(-5.2, 5.2), xlabel="x (m)", ylabel="y (m)")
        ax2.set_aspect("equal")
        ax2.grid(alpha=0.3)
    _outcome_legend(plt, fig, cols, "targets", bottom=0.04)
    return fig


def _outcome_legend(plt, fig, cols: int, targets: str, bottom: float) -> None:
    """The legend of the trajectory figures (outcome colours, start, targets) below the
    panels, and the layout that leaves it room."""
    handles = [plt.Line2D([], [], color=c, label=k) for k, c in OUTCOME_COLOURS]
    handles += [plt.Line2D([], [], color="tab:blue", marker="o", ls="", label="start"),
                plt.Line2D([], [], color="k", marker="x", ls="", label=targets)]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles) if cols > 1 else 3,
               fontsize=8)
    fig.tight_layout(rect=(0, bottom if cols > 1 else 0.07, 1, 1))


def main(argv: list[str] | None = None) -> int:
    from uavjax import cli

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
