"""`hpc-lfdem` command line: one subcommand per job. Each subcommand module exposes
`add_parser(subparsers)` and the function it registers as `func`."""
from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    from hpc_lfdem import run_cli, study
    from hpc_lfdem.rigidity import cli as rigidity_cli

    parser = argparse.ArgumentParser(
        prog="hpc-lfdem",
        description="MPI-parallel 2D LF-DEM for shear-thickening suspensions and rigid clusters.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    run_cli.add_parser(sub)
    rigidity_cli.add_parser(sub)
    study.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
