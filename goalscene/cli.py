"""The `goalscene` console script: one subcommand per library function.

Each stage adds its own subcommands from its `commands` module (a `register(subparsers)`
function); this file only dispatches and turns a `GoalsceneError` into one line on stderr and its
exit code. The `commands` modules import their stage's heavy dependencies (Warp, open3d,
Pinocchio, Unified Planning) inside the subcommand that needs them, so `goalscene plan` never
loads Warp.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import os
import sys

from goalscene import __version__
from goalscene.domain.errors import GoalsceneError, InputFileError

INTERNAL_ERROR = 70  # sysexits' EX_SOFTWARE: an exception no check turned into a GoalsceneError
OUT_OF_MEMORY = 71

# The stages' `commands` modules, in the order their subcommands are listed in `--help`.
COMMAND_MODULES = (
    "goalscene.planner.commands",
    "goalscene.perception.commands",
    "goalscene.perception.grounding.commands",
    "goalscene.grasping.commands",
    "goalscene.execution.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="goalscene",
        description="Goal-directed manipulation: PDDL goal scenes, perception, planning, execution.",
        allow_abbrev=False,
    )
    parser.add_argument("-V", "--version", action="version", version=f"goalscene {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for subparser in sub.choices.values():  # `--engin` is not `--engine`, in every subcommand
        subparser.allow_abbrev = False
    return parser


def _parse_args(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace:
    """`parser.parse_args(argv)`; with `--json` among the arguments, a usage error (exit 2) is also
    printed as the JSON object `{"status": "error", "error": ..., "exit_code": 2}` on stdout."""
    if "--json" not in argv:
        return parser.parse_args(argv)
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            return parser.parse_args(argv)
    except SystemExit as exc:
        lines = captured.getvalue().strip().splitlines()
        if exc.code == 2 and lines:
            error = lines[-1].split(": error: ", 1)[-1]
            print(json.dumps({"status": "error", "error": error, "exit_code": 2}, indent=2))
        raise
    finally:
        sys.stderr.write(captured.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = _parse_args(parser, sys.argv[1:] if argv is None else list(argv))
    try:
        return int(args.func(args) or 0)
    except GoalsceneError as exc:
        print(f"goalscene: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("goalscene: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a file-system refusal no check foresaw: still the input file's problem
        where = f"{exc.filename}: " if exc.filename else ""
        return _unforeseen(args, f"{where}{exc.strerror or exc}", InputFileError.exit_code)
    except MemoryError:
        return _unforeseen(args, "out of memory (a smaller budget or image may fit)", OUT_OF_MEMORY)
    except Exception as exc:  # a bug: one line, and the traceback only when asked for
        if os.environ.get("GOALSCENE_TRACEBACK"):
            raise
        message = f"internal error, {type(exc).__name__}: {str(exc)[:300]} (a bug; GOALSCENE_TRACEBACK=1 shows where)"
        return _unforeseen(args, message, INTERNAL_ERROR)


def _unforeseen(args: argparse.Namespace, message: str, code: int) -> int:
    """An error no command turned into its own line: one line on stderr, and with --json the
    error object on stdout too (as the commands print theirs)."""
    print(f"goalscene: error: {message}", file=sys.stderr)
    if getattr(args, "json", False):
        print(json.dumps({"status": "error", "error": message, "exit_code": code}, indent=2))
    return code


if __name__ == "__main__":
    sys.exit(main())
