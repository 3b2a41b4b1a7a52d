"""The ``c3rc`` command line: a console script in the dev venvs, ``blender -b --command c3rc`` in Blender.

Each sub-command imports what it needs lazily, so ``c3rc --version`` and the numpy-only commands start
without loading bpy.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from .version import version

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


def build_parser() -> argparse.ArgumentParser:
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
    for add in _extra_commands():
        add(sub)
    return parser


# Modules that define sub-commands, each with ``add_parser(subparsers)``; they import heavy things
# (bpy, gpu, plotting) only when their command runs.
COMMAND_MODULES = ["render_cmd", "core_cmd", "compare_cmd"]


def _extra_commands() -> list[Callable[[argparse._SubParsersAction], None]]:
    import importlib

    return [importlib.import_module(f"{__package__}.{m}").add_parser for m in COMMAND_MODULES]


def run(argv: Sequence[str]) -> int:
    """Parse ``argv`` and run the sub-command; returns the exit status instead of exiting."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(argv))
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


def write_json(path: str | Path, data: object) -> None:
    """Write ``data`` as indented JSON, creating parent folders."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=2) + "\n")


def main() -> None:
    """Console-script entry point."""
    sys.exit(run(sys.argv[1:]))


def blender_command(argv: list[str]) -> int:
    """Entry point for ``bpy.utils.register_cli_command``."""
    return run(argv)
