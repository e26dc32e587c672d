"""Evaluate trained policies and BUG2 with the paper's protocol (SPEC section 6).

Not implemented yet: it needs the learners (train.py) and the BUG2 baseline. This script
validates its options and says so plainly instead of pretending to evaluate.
"""

from __future__ import annotations

from pathlib import Path

from uavjax import cli


def main(argv: list[str] | None = None) -> int:
    parser = cli.Parser(prog="eval.py", description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", default=None)
    parser.add_argument("--approach", default=None, help="bug2 or a paper approach name")
    parser.add_argument("--trials", type=cli.positive_int, default=100)
    parser.add_argument("--paper", action="store_true", help="the whole sweep of the paper")
    cli.add_env_arguments(parser)
    args = parser.parse_args(argv)
    if args.run_dir is not None and not Path(args.run_dir).is_dir():
        cli.fail(parser.prog, f"run directory not found: {args.run_dir}")
    print("eval.py: evaluation is not implemented yet (open issues: the learners, then the "
          "evaluation sweep and BUG2); nothing was evaluated.")
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
