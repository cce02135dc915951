"""Command line: ``wldm <command>`` (also ``python -m wldm <command>``)."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="wldm", description="WL-DM on TorchRL")
    sub = parser.add_subparsers(dest="command", required=True)
    q = sub.add_parser("quickstart", help="the small embedded default job (make run)")
    q.add_argument("overrides", nargs="*", help="config overrides, e.g. combos=[ODWB] seed=1")
    c = sub.add_parser("check", help="acceptance check of a suite's scene and expert")
    c.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of python -m wldm.envs.check")
    args = parser.parse_args(argv)

    if args.command == "quickstart":
        from wldm.config import load_config
        from wldm.quickstart import run

        run(load_config("quickstart", args.overrides))
        return 0
    if args.command == "check":
        from wldm.envs.check import main as check_main

        return check_main(args.rest)
    parser.error(f"unknown command {args.command!r}")
    return 2
