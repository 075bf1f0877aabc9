"""Task planning: PDDL goal scenes solved by classical planners, plans validated.

Public API (imported lazily, so `import planner` does not load Unified Planning):
`plan_problem`, `raise_for_status`, `load_problem`, `get_engine`, `ENGINES`, `Engine`,
`validate_plan`, `check_plan`, `PlanValidation`, `parse_plan`, `read_plan`.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "plan_problem": "planner.planning",
    "raise_for_status": "planner.planning",
    "DEFAULT_TIMEOUT": "planner.planning",
    "load_problem": "planner.problem",
    "get_engine": "planner.engines",
    "ENGINES": "planner.engines",
    "DEFAULT_ENGINE": "planner.engines",
    "Engine": "planner.engines",
    "validate_plan": "planner.validate",
    "check_plan": "planner.validate",
    "PlanValidation": "planner.validate",
    "parse_plan": "planner.planfile",
    "read_plan": "planner.planfile",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'planner' has no attribute {name!r}")
