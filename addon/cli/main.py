"""The ``c3rc`` command line: a console script in the dev venvs, ``blender -b --command c3rc`` in Blender.

Each sub-command imports what it needs lazily, so ``c3rc --version`` and the numpy-only commands start
without loading bpy. The console command of the venvs is ``dev.console.main``: this parser plus the
developer tools.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from ..version import version

CLI_ID = "c3rc"


class CLIError(Exception):
    """A user mistake on the command line: printed as one line, exit status 2."""


def _cmd_doctor(args: argparse.Namespace) -> int:
    from . import doctor

    report = doctor.collect(init_gpu=True)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print("\n".join(doctor.format_lines(report)))
    return 0 if report.get("gpu") else 1


def build_parser(dev_commands: Sequence[CommandAdder] | None = None) -> argparse.ArgumentParser:
    """The parser; ``dev_commands`` add the developer tools, else they are placeholders that explain."""
    from . import render

    parser = argparse.ArgumentParser(
        prog="c3rc", description="C3RC Reflections: mirror reflections on curved reflectors"
    )
    parser.add_argument("--version", action="version", version=f"c3rc_reflections {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser(
        "doctor", help="report Blender, Python, numpy and the GPU backend (exit 1 without GPU)"
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_cmd_doctor)
    render.add_parser(sub)
    for add in dev_commands if dev_commands is not None else [_add_dev_placeholders]:
        add(sub)
    return parser


# The developer tools (``addon/dev``: stability, bench, compare) are not in the extension zip; the
# venvs' console command (``dev.console``) hands their parsers in, elsewhere they only say where they run.
DEV_COMMAND_NAMES = {
    "stability": "the numerical stability report",
    "bench": "the benchmarks",
    "compare": "the comparison against Cycles",
}
CommandAdder = Callable[[argparse._SubParsersAction], None]


def _add_dev_placeholders(sub: argparse._SubParsersAction) -> None:
    for name, what in DEV_COMMAND_NAMES.items():
        p = sub.add_parser(
            name, help=f"{what} (a developer tool: not in the installed extension)", add_help=False
        )
        p.set_defaults(func=_dev_only, dev_what=what)


def _dev_only(args: argparse.Namespace) -> int:
    raise CLIError(
        f"'{args.command}' ({args.dev_what}) is a developer tool and is not part of the installed "
        "extension; run it from a clone of the repository: `make venv`, then `.venv/bin/c3rc "
        f"{args.command} ...` (see the README)"
    )


def run(argv: Sequence[str], dev_commands: Sequence[CommandAdder] | None = None) -> int:
    """Parse ``argv`` and run the sub-command; returns the exit status instead of exiting."""
    parser = build_parser(dev_commands)
    try:
        # Known args only: a developer tool's placeholder must explain itself whatever flags follow
        # (argparse's REMAINDER does not take a leading option such as `bench --quick`).
        args, extra = parser.parse_known_args(list(argv))
        if extra and getattr(args, "func", None) is not _dev_only:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # --help, --version and usage errors exit through argparse
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except CLIError as exc:
        print(f"c3rc {args.command}: error: {exc}", file=sys.stderr)
        return 2


def write_json(path: str | Path, data: object, flag: str = "--json") -> None:
    """Write ``data`` as indented JSON, creating parent folders; atomic, CLIError when it cannot."""
    from .outputs import write_one

    write_one(path, flag, json.dumps(data, indent=2) + "\n")


def blender_command(argv: list[str]) -> int:
    """Entry point for ``bpy.utils.register_cli_command``."""
    return run(argv)
