"""One exception root for goalscene, one subclass per kind of bad input or failure.

Every subclass carries its own process exit code, so the CLI can turn any of them into one line
on stderr and a distinct status without a traceback. Messages name the problem and, where there
is a choice, the valid choices.
"""

from __future__ import annotations


class GoalsceneError(Exception):
    """Root of every error goalscene raises on purpose."""

    exit_code: int = 1


class UsageError(GoalsceneError):
    """Command-line arguments that parse but contradict each other or are missing together
    (the same exit code argparse gives a bad option)."""

    exit_code = 2


class InputFileError(GoalsceneError):
    """A file that is missing or cannot be read."""

    exit_code = 3


class PDDLSyntaxError(GoalsceneError):
    """A domain or problem file that is not valid PDDL (the message names the file)."""

    exit_code = 4


class SceneFormatError(GoalsceneError):
    """A goal-scene sidecar, a frame folder or another structured file with a bad field."""

    exit_code = 5


class UnknownObjectError(GoalsceneError):
    """A name (object, model, frame) that the problem or library does not define."""

    exit_code = 6


class UnsolvableGoalError(GoalsceneError):
    """The planner proved that the goal cannot be reached from the initial state."""

    exit_code = 7


class PlanningTimeoutError(GoalsceneError):
    """A planner (task or motion) ran out of its time budget."""

    exit_code = 8


class InvalidPlanError(GoalsceneError):
    """A plan that the validator rejects."""

    exit_code = 9


class ObservationError(GoalsceneError):
    """A depth frame that cannot be used: empty, all invalid, wrong shape."""

    exit_code = 10


class UnknownChoiceError(GoalsceneError):
    """A name chosen from a registry (engine, planner, plugin, device) that does not exist."""

    exit_code = 11


class PerceptionError(GoalsceneError):
    """Pose estimation failed to produce an estimate."""

    exit_code = 12


class MotionError(GoalsceneError):
    """No inverse-kinematics solution, no collision-free motion, or a motion failing re-validation."""

    exit_code = 13


class ExecutionError(GoalsceneError):
    """The plan-and-execute loop could not reach the goal scene."""

    exit_code = 14


class GraspError(GoalsceneError):
    """An object the gripper cannot grasp: no antipodal pair fits it, or none of its grasp
    candidates has a collision-free, reachable grasp and approach (the message names the object
    and the most common reason)."""

    exit_code = 15


class PerceptionBudgetError(PerceptionError):
    """The time budget of a pose estimate (`--budget`) ran out before its first whole-scene
    hypothesis (every object placed once): the message names the budget and how far it got."""

    exit_code = 16


def quoted(value: object, limit: int = 60) -> str:
    """`value`'s repr for a one-line message, cut to `limit` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def choices_message(kind: str, name: str, valid: list[str] | tuple[str, ...]) -> str:
    """`unknown engine 'x'; valid: a, b, c` — the shape of every unknown-choice message."""
    return f"unknown {kind} {name!r}; valid: {', '.join(sorted(valid))}"
