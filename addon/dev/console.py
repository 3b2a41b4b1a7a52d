"""The venvs' ``c3rc`` console command: the product's commands plus the developer tools."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from ..cli import main as cli
from . import commands, compare_cmd

DEV_COMMANDS = [commands.add_parser, compare_cmd.add_parser]
CLIError = cli.CLIError


def run(argv: Sequence[str]) -> int:
    """``cli.run`` with stability, bench and compare available; returns the exit status."""
    return cli.run(argv, DEV_COMMANDS)


def main() -> None:
    """Console-script entry point."""
    sys.exit(run(sys.argv[1:]))
