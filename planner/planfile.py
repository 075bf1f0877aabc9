"""The IPC / VAL plan-file format: one `(action arg ...)` a line, `;` comments, blank lines.

Timed lines as written by temporal planners (`0.000: (action arg ...) [1.000]`) are accepted too.
"""

from __future__ import annotations

import re
from pathlib import Path

from goalscene.domain.errors import InvalidPlanError
from goalscene.domain.scenefile import read_text
from goalscene.domain.types import Action, Plan

SHOWN = 120  # characters of a bad line an error message quotes
_LINE = re.compile(r"^(?:\d+(?:\.\d+)?\s*:\s*)?\(\s*([^()\s]+)((?:\s+[^()\s]+)*)\s*\)\s*(?:\[[^\]]*\])?$")


def parse_plan(text: str, source: str = "<plan>") -> Plan:
    """The plan in `text`; InvalidPlanError names the line that is not `(action arg ...)`."""
    actions = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        match = _LINE.match(line)
        if not match:
            got = raw.strip()
            shown = repr(got) if len(got) <= SHOWN else f"{got[:SHOWN]!r}... ({len(got)} characters)"
            raise InvalidPlanError(f"{source}: line {lineno}: expected '(action arg ...)', got {shown}")
        actions.append(Action(match.group(1).lower(), tuple(a.lower() for a in match.group(2).split())))
    return Plan(tuple(actions))


def read_plan(path: str | Path) -> Plan:
    """The plan in the file `path` (InputFileError if it cannot be read)."""
    return parse_plan(read_text(Path(path)), str(path))
