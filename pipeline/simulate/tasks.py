"""The five tasks of the study (paper §7.2) as plans of atomic movements, with their rules.

:func:`get_task` gives a :class:`TaskSpec`: initial and target configuration and the paper's
plan of ``fetch``/``put`` :class:`Step` items (2 atomic movements each: minima 4, 12, 8, 8,
8); :func:`new_world` builds its start state, :func:`goal_reached` and :func:`judge` decide
an attempt.

Method: docs/simulation.md, *Tasks and rules*.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from pipeline.simulate.rule_world import NOT_ON_TARGET, World
from pipeline.simulate.scene import RELEASE_LIFT_M, Scene
from study.errors import UserError

MAX_ATTEMPTS: Final[int] = 3  # paper Table 4: "a maximum of 3 trials"


@dataclass(frozen=True)
class Step:
    """One pick-and-place step of a plan: fetch a cube, or put the held cube at a place."""

    kind: str  # "fetch" or "put"
    cube: str
    place: str = ""  # for "put"

    @property
    def atomic(self) -> int:
        """Atomic movements of the step done right: a displacement and a gripper change."""
        return 2


@dataclass(frozen=True)
class TaskSpec:
    """A task: number, text, platform mode, initial and target configuration, plan."""

    number: int
    title: str
    mode: str | None  # None, "hoop" or "platform"
    initial: tuple[tuple[str, str], ...]  # (cube, place) at the start
    goal: tuple[tuple[str, str], ...]  # (cube, place) of the target configuration
    plan: tuple[Step, ...]

    @property
    def min_atomic(self) -> int:
        """Minimal atomic movements (paper §7.2): home-to-X, grab, X-to-Y, release, ..."""
        return sum(s.atomic for s in self.plan)

    @property
    def cubes(self) -> tuple[str, ...]:
        return tuple(c for c, _ in self.initial)


def _plan(*moves: tuple[str, str]) -> tuple[Step, ...]:
    """Plan from (cube, destination) pairs: fetch the cube, put it at the destination."""
    steps: list[Step] = []
    for cube, dest in moves:
        steps += [Step("fetch", cube), Step("put", cube, dest)]
    return tuple(steps)


#: The paper's tasks (§7.2), with its example sequences of atomic movements.
TASKS: Final[dict[int, TaskSpec]] = {
    1: TaskSpec(1, "Take a cube from region B to region A", None,
                (("c1", "B"),), (("c1", "A"),), _plan(("c1", "A"))),
    2: TaskSpec(2, "Swap cubes between regions B and A, using region C as auxiliary", None,
                (("c1", "A"), ("c2", "B")), (("c1", "B"), ("c2", "A")),
                _plan(("c1", "C"), ("c2", "A"), ("c1", "B"))),
    3: TaskSpec(3, "Bring cubes from regions A and B to the hoop", "hoop",
                (("c1", "A"), ("c2", "B")), (("c1", "hoop"), ("c2", "hoop")),
                _plan(("c1", "hoop"), ("c2", "hoop"))),
    4: TaskSpec(4, "Pile cubes in region A", None,
                (("c1", "C"), ("c2", "B")), (("c1", "A"), ("c2", "on:c1")),
                _plan(("c1", "A"), ("c2", "on:c1"))),
    5: TaskSpec(5, "Move a cube from platform to A, then from B to platform", "platform",
                (("c1", "platform"), ("c2", "B")), (("c1", "A"), ("c2", "platform")),
                _plan(("c1", "A"), ("c2", "platform"))),
}


def get_task(number: object) -> TaskSpec:
    """The task of that number; an unknown task is a :class:`UserError`."""
    try:
        n = int(str(number))
    except ValueError:
        n = None
    if n not in TASKS:
        raise UserError(f"unknown task {number!r}: expected one of "
                        f"{', '.join(str(k) for k in TASKS)} (paper §7.2)")
    return TASKS[n]


def place_point(scene: Scene, world: World | None, place: str,
                drop_clearance: float | None = None) -> np.ndarray:
    """Where a cube's centre goes for ``place`` (3,): rest height plus a small release lift;
    for the hoop, ``drop_clearance`` (m, default the scene's) above its rim."""
    s = scene.cube_size
    if place in scene.regions:
        return scene.region_point(place) + [0.0, 0.0, RELEASE_LIFT_M]
    if place == "hoop":
        p = scene.hoop_drop_point()
        if drop_clearance is not None:
            p[2] = scene.platform_top_z + s / 2 + drop_clearance
        return p
    if place == "platform":
        return scene.on_platform_point() + [0.0, 0.0, RELEASE_LIFT_M]
    if place.startswith("on:"):
        if world is None:
            raise ValueError("placing on a cube needs the world state")
        base = world.cubes[place[3:]].pos
        return np.array([base[0], base[1], world.cube_top(place[3:]) + s / 2 + RELEASE_LIFT_M])
    raise UserError(f"unknown place {place!r}: expected a region, 'hoop', 'platform' or "
                    "'on:<cube>'")


def initial_cubes(task: TaskSpec, scene: Scene) -> dict[str, tuple[np.ndarray, str]]:
    """Cube centres and supports of the task's initial configuration."""
    out: dict[str, tuple[np.ndarray, str]] = {}
    for cube, place in task.initial:
        if place == "platform":
            out[cube] = (scene.on_platform_point(), "platform")
        elif place in scene.regions:
            out[cube] = (scene.region_point(place), "table")
        else:
            raise ValueError(f"task {task.number}: initial place {place!r} not supported")
    return out


def new_world(task: TaskSpec, scene: Scene, rng: np.random.Generator | None = None,
              tcp: np.ndarray | None = None, **kwargs: object) -> World:
    """A fresh world in the task's initial configuration."""
    return World(scene, task.mode, initial_cubes(task, scene), rng=rng, tcp=tcp,
                 **kwargs)  # type: ignore[arg-type]


def on_place(world: World, cube: str, place: str) -> bool:
    """Whether ``cube`` rests at ``place`` in ``world``."""
    c = world.cubes[cube]
    if place in world.scene.regions:
        return world.in_region(cube, place)
    if place in ("hoop", "platform"):
        return c.support == place
    if place.startswith("on:"):
        return c.support == f"cube:{place[3:]}"
    return False


def goal_reached(task: TaskSpec, world: World) -> bool:
    """Every cube on its target and no failure (and nothing held)."""
    if world.failure is not None or world.held is not None:
        return False
    return all(on_place(world, c, p) for c, p in task.goal)


def judge(task: TaskSpec, world: World) -> tuple[str, str | None]:
    """(outcome, failure rule) of an attempt that has ended in ``world``."""
    if world.failure is not None:
        return "fail", world.failure
    if goal_reached(task, world):
        return "success", None
    return "fail", NOT_ON_TARGET
