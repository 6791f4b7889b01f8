"""Start-goal pairs of the closed-loop drives: fixed, seeded, in the test strip only.

Both ends of a pair lie in the terrain's test strip (`routes.regions`, the strip no
training or validation route enters), on cells the route planner's hazard rules leave
free for the rover's centre (`marstrav.sim.hazards`), ``min_distance_m`` to
``max_distance_m`` apart. The rover starts facing the goal. The draw has its own random
stream per (seed, terrain) (`marstrav.sim.routes.route_rng`, stream "navigate"), so
the pairs do not move when the training or test routes change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marstrav.errors import InputError
from marstrav.sim.hazards import HazardMap
from marstrav.sim.routes import route_rng

MAX_TRIES_PER_PAIR = 2000  # a strip with free ground yields a pair in a few tries


@dataclass(frozen=True)
class NavPair:
    pair_id: str  # "<terrain>-nav<k>"
    terrain: str
    start_xy_m: tuple[float, float]  # map frame (the terrain's DTM)
    goal_xy_m: tuple[float, float]
    start_yaw_rad: float  # facing the goal

    @property
    def straight_line_m(self) -> float:
        return float(np.hypot(self.goal_xy_m[0] - self.start_xy_m[0], self.goal_xy_m[1] - self.start_xy_m[1]))


def inside_box(x_m: float, y_m: float, box_m) -> bool:
    """Whether (x, y) lies in [x_min, x_max] x [y_min, y_max]."""
    x_min, x_max, y_min, y_max = box_m
    return bool(x_min <= x_m <= x_max and y_min <= y_m <= y_max)


def draw_pairs(
    terrain: str,
    hazards: HazardMap,
    box_m,
    count: int,
    min_distance_m: float,
    max_distance_m: float,
    seed: int,
) -> list[NavPair]:
    """`count` pairs in the box [x_min, x_max, y_min, y_max] (module doc); InputError when the
    box has no room for one."""
    if not 0 < min_distance_m <= max_distance_m:
        raise InputError(
            None, f"navigate.pairs: need 0 < min_distance_m <= max_distance_m, got {min_distance_m}, {max_distance_m}"
        )
    rng = route_rng(seed, terrain, "navigate")
    x_min, x_max, y_min, y_max = box_m

    def free(x: float, y: float) -> bool:
        return inside_box(x, y, box_m) and bool(hazards.lookup(hazards.free, np.array([x]), np.array([y]))[0])

    pairs = []
    for k in range(count):
        for _ in range(MAX_TRIES_PER_PAIR):
            start = (float(rng.uniform(x_min, x_max)), float(rng.uniform(y_min, y_max)))
            distance_m, bearing = float(rng.uniform(min_distance_m, max_distance_m)), float(rng.uniform(-np.pi, np.pi))
            goal = (start[0] + distance_m * np.cos(bearing), start[1] + distance_m * np.sin(bearing))
            if free(*start) and free(*goal):
                pairs.append(
                    NavPair(f"{terrain}-nav{k:02d}", terrain, start, (float(goal[0]), float(goal[1])), bearing)
                )
                break
        else:
            raise InputError(
                terrain,
                f"no start-goal pair {min_distance_m}-{max_distance_m} m apart on free ground of the test strip "
                f"{list(box_m)} after {MAX_TRIES_PER_PAIR} tries",
            )
    return pairs
