"""The `slam` command line: one entry point, subcommands registered from each room.

Each subcommand module exposes `HELP` (one line), `configure(parser)` and `run(args) -> int`; modules are imported
only when needed so `slam --help` stays fast and a broken optional room does not take the others down.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from datasets.errors import InputError

# name -> module implementing it
COMMANDS: dict[str, str] = {
    "info": "datasets.info_command",
    "sim": "datasets.sim.command",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="slam",
        description="CLEAR-IR SLAM: localise in the dark with the RealSense D455 active-IR stream.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP,
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        module.configure(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._module.run(args) or 0)
    except InputError as e:
        print(f"slam {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"slam {args.command}: interrupted; outputs written so far are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
