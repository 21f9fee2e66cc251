"""door_trials: the command-line edge of the behavior package (degrees at the edge, SI inside)."""

import argparse
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='door_trials', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('version', help='print the package version')
    args = parser.parse_args(argv)
    if args.command == 'version':
        print('door_trials 0.1.0')
    return 0


if __name__ == '__main__':
    sys.exit(main())
