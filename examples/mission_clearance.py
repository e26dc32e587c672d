"""How close a policy flies to scenario 2's risers on the waypoint mission, and where it fails.

    python examples/mission_clearance.py --run-dir runs/A --step 806400 [--run-dir runs/B ...]

Flies each run's checkpoint (default its latest; --step applies to every run) through the
protocol's 100 waypoint missions (eval.py's trials, --seed, --trials) and prints its success,
the smallest x-y distance from the vehicle to a riser's surface per mission (median and range
over the successful and the failed ones), and for each collision the leg, the position, the
distance to the nearest riser's surface and the control steps since the last waypoint.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uavjax import cli


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="examples/mission_clearance.py", description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", action="append", type=Path, required=True,
                        help="a training run (may repeat)")
    parser.add_argument("--step", type=cli.positive_int, default=None,
                        help="checkpoint (default the latest)")
    parser.add_argument("--trials", type=cli.positive_int, default=100, help="default 100")
    parser.add_argument("--seed", type=cli.integer, default=0, help="trial set (default 0)")
    args = parser.parse_args(argv)

    from uavjax import checkpoint, envs, protocol
    from uavjax.envs import worlds
    from uavjax.envs.config import WAYPOINTS
    from uavjax.policy import load_policy

    env = envs.make(scenario=2, task="waypoint")
    waypoints = np.asarray(WAYPOINTS[2])
    for run_dir in args.run_dir:
        try:
            policy = load_policy(run_dir, args.step)
            r = protocol.evaluate(env, args.trials, args.seed, policy, run_dir)
        except checkpoint.CheckpointError as err:
            cli.fail(parser.prog, str(err))
        s = r.stats
        path = np.asarray(s.path)  # (steps + 1, trials, 3), NaN after the end
        gap = np.asarray(worlds.clearance(worlds.risers(), path[..., :2]))  # (steps + 1, trials)
        nearest = np.nanmin(gap, axis=0)
        ok = np.asarray(s.success) > 0
        print(f"{run_dir} (step {policy.step}): success {100 * ok.mean():.0f} %")
        for name, mask in (("successes", ok), ("failures", ~ok)):
            if mask.any():
                d = nearest[mask]
                print(f"  smallest distance to a riser's surface, {name}: median "
                      f"{np.median(d):.2f} m, range {d.min():.2f}-{d.max():.2f} m")
        for i in np.flatnonzero(np.asarray(s.collision) > 0):
            end, leg = int(s.steps[i]), int(s.waypoints[i])
            since = end
            if leg > 0:  # the step of the last arrival
                reached = np.linalg.norm(path[:end + 1, i] - waypoints[leg - 1], axis=1)
                since = end - int(np.flatnonzero(reached < env.config.arrival_radius)[0])
            print(f"  trial {i}: collision on leg {leg + 1} at {np.round(path[end, i], 2)}, "
                  f"{gap[end, i]:.2f} m from a riser, {since} steps after "
                  f"{'the start' if leg == 0 else f'waypoint {leg}'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
