"""door_trials: the command-line edge of the behavior package (degrees at the edge, SI inside).

Each group of subcommands lives in its own module exposing `register(subparsers)`, which adds
its parsers and sets `func` (args -> exit status) on each.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules that contribute subcommands; each has register(subparsers).
SUBCOMMAND_MODULES = [
    'cli_trials',
    'cli_kinematics',
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='door_trials', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(f'atrv_trials.{name}').register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == '__main__':
    sys.exit(main())
