"""
The ``flexjoint`` command: one entry point for the tools (docs/interfaces.md).

On a colcon install it runs as ``ros2 run flexjoint_ros flexjoint <subcommand>``.
"""

import argparse
import json
from pathlib import Path
import sys
import time


def _progress(step: int, n_steps: int, started=[None]) -> None:  # noqa: B006 - a timer
    now = time.monotonic()
    if started[0] is None or step == 0:
        started[0] = now
    rate = step / (now - started[0]) if now > started[0] else 0.0
    print(f'  step {step:>7d} / {n_steps}  ({100.0 * step / n_steps:5.1f} %)  '
          f'{rate:8.0f} steps/s', file=sys.stderr, flush=True)


def cmd_paper_table(args) -> int:
    """Simulate in process and print the paper table (and plots with --plots)."""
    from ..core.scenario import load_scenario
    from ..core.simulation import simulate
    from .analysis import case_estimates, CASES, format_table, paper_table

    overrides = {'duration_s': args.duration} if args.duration else None
    scenario = load_scenario(args.scenario, overrides)
    history = simulate(scenario, progress=None if args.json else _progress)
    table = paper_table(history, scenario)
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        print(format_table(table))
    if args.plots:
        from .plots import write_figures
        estimates = {case: case_estimates(history, scenario, case) for case in CASES}
        paths = write_figures(history, scenario, estimates, table['windows'], args.plots)
        print(f'wrote {len(paths)} figures to {args.plots}', file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='flexjoint', description=__doc__.splitlines()[1])
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('paper-table', help='in-process run of a scenario and the paper table')
    p.add_argument('scenario', nargs='?', default=None, help='scenario YAML (default: paper)')
    p.add_argument('--json', action='store_true', help='print the table as JSON')
    p.add_argument('--duration', type=float, default=None, help='simulated seconds')
    p.add_argument('--plots', type=Path, default=None, help='directory for the PNG figures')
    p.set_defaults(func=cmd_paper_table)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as error:
        print(f'flexjoint {args.command}: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
