"""What the plan-and-execute loop passes and returns: its settings, a grounded observation, a step's
record, the run's result, and the progress line printed per action."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from goalscene.domain.scenefile import Fact, GoalScene
from goalscene.domain.types import Plan, Scene, SceneEstimate
from goalscene.planner.engines import RUN_ENGINE, RUN_TIMEOUT


class RunStatus(str, enum.Enum):
    SUCCEEDED = "succeeded"
    FAILED = "failed"


@dataclass(frozen=True)
class LoopSettings:
    """The loop's limits: replans, grasp retries per action, actions in all; the task planner's
    engine and timeout [s] for each plan (default the anytime search bench/planning.py chose for
    the loop: never longer than LAMA-first's plan, optimal wherever the optimum is known there);
    each motion query's time limit [s]."""

    max_replans: int = 5
    max_grasp_retries: int = 3
    max_actions: int = 40
    engine: str = RUN_ENGINE
    plan_timeout: float = RUN_TIMEOUT
    motion_time_limit: float = 1.0


@dataclass(frozen=True)
class Grounded:
    """A grounded observation: the belief (world frame), its facts, and the goal scene to plan and
    refine with (the declared one plus any pose symbols made for perceived positions)."""

    belief: Scene
    facts: frozenset[Fact]
    goal_scene: GoalScene
    estimate: SceneEstimate | None = None
    perception_time: float = 0.0  # [s]
    warnings: tuple[str, ...] = ()
    perception_mode: str = ""  # 'tracked' from the carried-over belief, or 'global' (afresh)
    impossible: tuple[str, ...] = ()  # the warnings of estimates no physical scene has (floating, interpenetrating)
    set_aside: frozenset[str] = frozenset()  # slots the loop set aside (a placement there failed): planned as not free


@dataclass(frozen=True)
class StepRecord:
    """One executed action: its grasp rank (picks), retries, refinement and perception times [s],
    robot time [s], and how the facts perceived after it differ from the expected ones."""

    index: int
    action: str
    grasp_rank: int | None
    grasp_retries: int
    motion_time: float
    robot_time: float
    perception_time: float
    perception_mode: str
    unexpected: tuple[str, ...]  # facts perceived but not expected
    missing: tuple[str, ...]  # facts expected but not perceived
    replanned: bool


@dataclass(frozen=True)
class RunResult:
    """The outcome of a run: status, reason and exit code (0 on success), what it did and took."""

    scene: str
    status: RunStatus
    reason: str
    exit_code: int
    steps: tuple[StepRecord, ...]
    plans: tuple[Plan, ...]
    replans: int
    grasp_retries: int  # grasps that held nothing: retried with another, or given up on for a fresh look
    perception_time: float  # [s] all estimates
    total_time: float  # [s] wall time of the run
    goal_perceived: bool
    goal_true: bool | None  # None: the backend has no true world to check
    extra: dict = field(default_factory=dict)


def progress_line(r: StepRecord, remaining: int) -> str:
    """`[3] (pick fetch mug table q-mug)  grasp #1  motion 0.41 s  robot 9.8 s  perception 1.2 s  facts as expected`;
    the grasp numbered from 1 = the best, as `goalscene grasps` prints it (`grasp_rank` is 0-based)."""
    retried = f" ({r.grasp_retries} retried)" if r.grasp_retries else ""
    grasp = "place" if r.grasp_rank is None else f"grasp #{r.grasp_rank + 1}{retried}"
    diff = "facts as expected"
    if r.unexpected or r.missing:
        diff = "facts " + " ".join([*(f"+{f}" for f in r.unexpected), *(f"-{f}" for f in r.missing)])
    return (
        f"[{r.index}] {r.action:<40} {grasp:<10} motion {r.motion_time:5.2f} s  robot {r.robot_time:5.1f} s  "
        f"perception {r.perception_time:5.2f} s ({r.perception_mode})  {diff}"
    )
