"""The `goalscene` console script: one subcommand per library function.

Each stage registers its own subcommands from its `commands` module (a `register(subparsers)`
function), so this file only dispatches and turns a `GoalsceneError` into one line on stderr and
its exit code. Stage modules are imported when their subcommand runs, not at start-up, so
`goalscene plan` never loads Warp, open3d or Pinocchio.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from domain.errors import GoalsceneError

# Modules with a `register(subparsers)` function, in the order their subcommands are listed.
COMMAND_MODULES = (
    "planner.commands",
    "perception.commands",
    "execution.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="goalscene",
        description="Goal-directed manipulation: PDDL goal scenes, perception, planning, execution.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # that stage has no commands yet
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except GoalsceneError as exc:
        print(f"goalscene: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("goalscene: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
