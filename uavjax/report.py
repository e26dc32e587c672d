"""The tables of evaluation results: one evaluation as text, a cell over training seeds in
one line, the held-out comparison, the checkpoint choice and the paper's Tables 1 and 2
beside the paper's figures (uavjax.protocol computes what they show)."""

from __future__ import annotations

import math
from pathlib import Path

import uavjax.envs as envs
from uavjax import zoo
from uavjax.protocol import LEVEL, ORDER, PAPER_NAV, PAPER_WAYPOINT, Cell, Result


def choice_table(results: dict[int, dict[str, Result]], chosen: int) -> str:
    """Markdown: one row per checkpoint, success (collisions) per setting."""
    names = list(next(iter(results.values())))
    lines = ["| checkpoint step | " + " | ".join(f"{n}: success (collisions)" for n in names)
             + " |", "|---:|" + "---:|" * len(names)]
    for step, rs in results.items():
        cells = [f"{100 * r.metrics['success']:.0f} % ({r.metrics['n_collision']})"
                 for r in rs.values()]
        mark = " (chosen)" if step == chosen else ""
        lines.append(f"| {step}{mark} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _pm(mean, std, digits=2) -> str:
    if mean is None or not math.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _verdict(low: float, high: float, paper: float) -> str:
    """Against the paper's figure, by our 95 % interval: above it, inside it, below it."""
    return "beats" if low > paper else ("misses" if high < paper else "ties")


def _ci(mean: float, low: float, high: float, digits: int = 0, unit: str = "") -> str:
    return f"{mean:.{digits}f}{unit} [{low:.{digits}f}, {high:.{digits}f}]"


def _runs(cell: Cell) -> str:
    """`3DDC-D-s2/seed{0,1,2}` (2000000): the runs of a cell and their checkpoint steps."""
    dirs = [Path(r.run_dir) for r in cell.results if r.run_dir is not None]
    if not dirs:
        return "-"
    steps = ", ".join(str(s) for s in sorted({r.checkpoint_step for r in cell.results}))
    parents = {d.parent for d in dirs}
    if len(dirs) > 1 and len(parents) == 1 and all(d.name.startswith("seed") for d in dirs):
        names = f"{dirs[0].parent.name}/seed{{{','.join(d.name[4:] for d in dirs)}}}"
    else:
        names = ", ".join(d.name for d in dirs)
    return f"`{names}` ({steps})"


def format_result(r: Result) -> str:
    """A plain-text table of one evaluation."""
    m = r.metrics
    rows = [
        ("approach", r.approach + (f" ({zoo.shown(r.run_dir)}, step {r.checkpoint_step})"
                                   if r.run_dir else "")),
        ("setting", f"scenario {r.scenario}, {r.task}, wind {'on' if r.wind else 'off'}, "
                    f"{r.trials} trials, seed {r.seed}"),
        ("success", f"{100 * m['success']:.0f} % ({m['n_success']}/{r.trials})"),
        ("collisions", f"{m['n_collision']}"),
        ("time-outs", f"{m['n_timeout']}"),
        ("time, all trials (s)", _pm(m["time_all"], m["time_all_std"])),
        ("time, successes (s)", _pm(m["time_success"], m["time_success_std"])),
        ("waypoints reached", f"{m['waypoint_pct']:.1f} %"),
        ("mean target distance (m)", f"{m['target_distance']:.2f}"),
        *([("success by obstacle count", ", ".join(
            f"{k}: {100 * v:.0f} % ({m['trials_by_obstacles'][k]})"
            for k, v in m["success_by_obstacles"].items()))]
          if "success_by_obstacles" in m else []),
        ("wall clock (s, any compile included)", f"{r.wall_s}"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def over_seeds(cell: Cell) -> str:
    """One line: a cell's figures over its training seeds, mean and 95 % interval."""
    c = cell.summary()
    seeds = ", ".join(str(s) for s in c["train_seeds"])
    steps = ", ".join(str(r.checkpoint_step) for r in cell.results)
    succ = [100 * c[k] for k in ("success", "success_low", "success_high")]
    line = (f"{c['approach']} over training seeds {seeds} (checkpoints {steps}): success "
            f"{_ci(*succ, 1, ' %')}")
    if c["task"] == "waypoint":
        line += (", waypoints " + _ci(c["waypoint_pct"], c["waypoint_pct_low"],
                                      c["waypoint_pct_high"], 1, " %"))
    time = _ci(c["time_all"], c["time_all_low"], c["time_all_high"], 1, " s")
    return (line + f", time, all trials {time}; {c['n_collision']:.1f} collisions and "
            f"{c['n_timeout']:.1f} time-outs per seed (mean and {100 * LEVEL:.0f} % interval: "
            "bootstrap over seeds and trials)")


def held_out_table(results: list[Result]) -> str:
    """Markdown: the approaches on the same held-out worlds, and success by obstacle
    count (trials in brackets)."""
    counts = sorted({k for r in results for k in r.metrics["success_by_obstacles"]})
    head = ["approach", "run", "success", "collisions", "time-outs", "time, successes (s)"]
    head += [f"{k} obst." for k in counts]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        m, by, n = r.metrics, r.metrics["success_by_obstacles"], r.metrics["trials_by_obstacles"]
        row = [r.approach, "" if r.run_dir is None else f"`{zoo.shown(r.run_dir)}` (step "
               f"{r.checkpoint_step})", f"{100 * m['success']:.0f} %", str(m["n_collision"]),
               str(m["n_timeout"]), _pm(m["time_success"], m["time_success_std"])]
        row += [f"{100 * by[k]:.0f} % ({n[k]})" if k in by else "" for k in counts]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def markdown_tables(cells: dict[tuple[int, str, str], Cell | None]) -> str:
    """The paper's Table 1 (navigation) and Table 2 (waypoints), ours beside theirs: every
    figure of ours is the mean over the cell's training seeds with its 95 % interval
    (`bootstrap_interval`), and the verdict against the paper uses the interval.

    `cells[(scenario, task, approach)]` is None for an approach without a trained run.
    """
    out = []
    titles = (("nav", "Table 1: navigation task"), ("waypoint", "Table 2: waypoint task"))
    for task, title in titles:
        if not any(k[1] == task for k in cells):
            continue
        wp = task == "waypoint"
        head = ["Scenario", "Approach", "Seeds", "Success % [95 % CI]", "paper", "vs paper",
                "Time, all trials (s) [95 % CI]", "paper", "Time, successes (s)"]
        head += ["Waypoints % [95 % CI]", "paper"] if wp else []
        head += ["Coll. / seed", "Time-outs / seed", "Runs (checkpoint step)"]
        lines = [f"**{title}** (ours beside the paper's; ours: mean over training seeds and "
                 "95 % interval, times in simulated seconds; the paper's: mean ± std)", "",
                 "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for scenario in envs.SCENARIOS:
            for approach in ORDER:
                key = (scenario, task, approach)
                if key not in cells:
                    continue
                cell = cells[key]
                paper = (PAPER_WAYPOINT if wp else PAPER_NAV)[(scenario, approach)]
                row = [str(scenario), approach]
                if cell is None:
                    row += ["0", "not trained", f"{paper[0]} %", "", "",
                            _pm(paper[1], paper[2]), ""]
                    row += ["", f"{paper[3]} %"] if wp else []
                    row += ["", "", ""]
                else:
                    c = cell.summary()
                    succ = [100 * c[k] for k in ("success", "success_low", "success_high")]
                    verdict = _verdict(succ[1], succ[2], paper[0])
                    if wp:
                        verdict += " / " + _verdict(c["waypoint_pct_low"],
                                                    c["waypoint_pct_high"], paper[3])
                    row += [str(c["seeds"]), _ci(*succ), f"{paper[0]} %", verdict,
                            _ci(c["time_all"], c["time_all_low"], c["time_all_high"], 2),
                            _pm(paper[1], paper[2]),
                            _pm(c["time_success"], c["time_success_std"])]
                    if wp:
                        row += [_ci(c["waypoint_pct"], c["waypoint_pct_low"],
                                    c["waypoint_pct_high"], 1), f"{paper[3]} %"]
                    row += [f"{c['n_collision']:.1f}", f"{c['n_timeout']:.1f}", _runs(cell)]
                lines.append("| " + " | ".join(row) + " |")
        if wp:
            lines += ["", "vs paper: success / waypoint percentage."]
        out.append("\n".join(lines))
    out.append("vs paper: beats where our 95 % interval lies above the paper's figure, misses "
               "where it lies below, ties where it holds it. The interval: a two-stage "
               "bootstrap over training seeds and trials (uavjax.protocol.bootstrap_interval);"
               " with one seed it holds only the trials' noise.")
    return "\n\n".join(out) + "\n"


def robustness_table(rows: list[dict], units: dict[str, str]) -> str:
    """eval.py --robustness: per factor a table, a row per value, a column per run: success %
    [95 % Wilson interval]."""
    out = []
    for factor in dict.fromkeys(r["factor"] for r in rows):
        mine = [r for r in rows if r["factor"] == factor]
        labels = list(dict.fromkeys(r["label"] for r in mine))
        unit = f" ({units[factor]})" if units.get(factor) else ""
        lines = [f"**{factor}**{unit}", "", "| value | " + " | ".join(labels) + " |",
                 "|---:|" + "---:|" * len(labels)]
        for value in dict.fromkeys(r["value"] for r in mine):
            cells = {r["label"]: r for r in mine if r["value"] == value}
            lines.append(f"| {value:g} | " + " | ".join(
                f"{100 * c['success']:.0f} [{100 * c['success_low']:.0f}, "
                f"{100 * c['success_high']:.0f}]" for c in (cells[lb] for lb in labels)) + " |")
        out.append("\n".join(lines) + "\n")
    return "\n".join(out)
