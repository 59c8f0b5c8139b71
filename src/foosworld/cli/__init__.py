"""The ``foosworld`` command: a thin layer over the package's API.

Each sub-command lives in a module of this package that defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``; :data:`COMMANDS` lists them in
the order ``--help`` shows them.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from types import ModuleType
from typing import Any

COMMANDS = ("demo", "render", "calibrate", "play", "match", "track", "experiments")

DESCRIPTION = """\
foosworld gives a football table a self-calibrating autonomous player.

It works out the camera (lens distortion, focal length, pose) and the table's
geometry from invariants every table shares, then tracks the ball and moves the
rods it controls. Start with `foosworld demo` (simulator, no hardware needed).
"""


class _Parser(argparse.ArgumentParser):
    """argparse that reads numbers as users type them: ``--lambda -3e-7``, ``--up -1,0,0`` and
    ``--eye -0.45,0.35,-1`` are values (argparse alone takes only ``-3`` or ``-0.5`` for numbers
    and calls the rest unknown options: "expected one argument"). Sub-command parsers inherit it."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d|\.\d)[\d.eE+\-,]*$")


def _load(name: str) -> ModuleType | None:
    try:
        return importlib.import_module(f"foosworld.cli.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"foosworld.cli.{name}":
            return None
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="foosworld", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"foosworld {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        mod = _load(name)
        if mod is None:
            continue
        p = sub.add_parser(
            mod.NAME,
            help=mod.HELP,
            description=getattr(mod, "DESCRIPTION", mod.HELP),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _version() -> str:
    from foosworld import __version__

    return __version__


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 0
    from foosworld.errors import UserError

    try:
        return int(args._run(args) or 0)
    except UserError as exc:
        print(f"foosworld {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
