"""``twin bench``: speed figures against a baseline measured in the same run."""

from __future__ import annotations

import argparse
import json

from twin.cli.args import integer, json_arg

__all__ = ["add"]


def _cmd_bench(args: argparse.Namespace) -> int:
    from twin.bench.report import print_bench

    if args.rl:
        from twin.bench.rl import run_rl_bench

        kind, result = "rl", run_rl_bench()
    elif args.parallel:
        from twin.bench.parallel import run_parallel_bench

        kind, result = "parallel", run_parallel_bench()
    elif args.line:
        from twin.bench.line import run_line_bench

        kind, result = "line", run_line_bench(days=args.days)
    else:
        from twin.bench.cell import run_bench

        kind, result = "cell", run_bench(cycles=args.cycles, repeats=args.repeats)
    if args.json:
        print(json.dumps(result))
    else:
        print_bench(result, kind)
    return 0


def add(sub) -> None:
    """Add ``bench`` to the sub-command parsers ``sub``."""
    p = sub.add_parser("bench", help="measure speed against raw mj_step")
    p.add_argument("--cycles", type=integer(1, 1000), default=2, help="cycles per repeat, 1 to 1000 (default 2)")
    p.add_argument("--repeats", type=integer(1, 1000), default=5,
                   help="repeats, 1 to 1000; medians are reported (default 5)")
    p.add_argument("--days", type=integer(1, 1000), default=20,
                   help="with --line: one-day runs per controller, 1 to 1000; medians are reported (default 20)")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--line", action="store_true", help="time a simulated day of the calibrated line instead")
    kind.add_argument("--rl", action="store_true", help="time the environment and DQN training (vs SB3)")
    kind.add_argument("--parallel", action="store_true",
                      help="time Ray: its start, a physics sweep on 1 and 2 workers, vectorised physics envs")
    json_arg(p)
    p.set_defaults(func=_cmd_bench)
