"""``conf/navigate`` as typed, checked dataclasses (marstrav.navigate reads them).

The closed-loop drive (issue #15): a rolling local cost map in the odometry frame
(`LocalMapConfig`, marstrav.navigate.local_map), A* on it (`PlannerConfig`,
marstrav.navigate.planner), and the drive's rate, speed and goal tolerance. Every value
is set in conf/navigate/default.yaml; these classes hold no defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

from marstrav.config_types import check

FUSIONS = ("latest", "mean")  # newest observation wins | running mean per cell


@dataclass
class LocalMapConfig:
    """``navigate.local_map``: a square grid in odom whose centre follows the rover."""

    side_m: float  # edge of the square
    cell_size_m: float
    fusion: str  # how a cell seen again combines with what it held (FUSIONS)

    def __post_init__(self) -> None:
        key = "navigate.local_map"
        check(self.cell_size_m > 0, f"{key}.cell_size_m", f"must be > 0, got {self.cell_size_m}")
        check(self.side_m > 0, f"{key}.side_m", f"must be > 0, got {self.side_m}")
        cells = self.side_m / self.cell_size_m
        check(
            abs(cells - round(cells)) <= 1e-6 and round(cells) >= 3,
            f"{key}.side_m",
            f"must be a whole number (>= 3) of {self.cell_size_m} m cells, got {self.side_m}",
        )
        check(self.fusion in FUSIONS, f"{key}.fusion", f"must be one of {FUSIONS}, got {self.fusion!r}")

    @property
    def num_cells(self) -> int:
        """Cells along each side."""
        return int(round(self.side_m / self.cell_size_m))


@dataclass
class PlannerConfig:
    """``navigate.planner``: A* edge cost = step length_m x (1 + alpha x cost of the cell entered)."""

    alpha: float  # weight of the costmap against path length
    unknown_cost: float  # cost of a cell never observed, on the costmap's [0, 1] scale

    def __post_init__(self) -> None:
        key = "navigate.planner"
        check(self.alpha >= 0, f"{key}.alpha", f"must be >= 0 (0: shortest path), got {self.alpha}")
        check(0.0 <= self.unknown_cost <= 1.0, f"{key}.unknown_cost", f"must be in [0, 1], got {self.unknown_cost}")


SOURCES = ("constant", "oracle", "geometric")  # besides these, any trained variant's name (conf/variants)


@dataclass
class PairsConfig:
    """``navigate.pairs``: seeded start-goal pairs in each terrain's test strip (marstrav.navigate.pairs)."""

    count_per_terrain: int
    min_distance_m: float
    max_distance_m: float

    def __post_init__(self) -> None:
        key = "navigate.pairs"
        check(self.count_per_terrain >= 1, f"{key}.count_per_terrain", f"must be >= 1, got {self.count_per_terrain}")
        check(self.min_distance_m > 0, f"{key}.min_distance_m", f"must be > 0, got {self.min_distance_m}")
        check(
            self.max_distance_m >= self.min_distance_m,
            f"{key}.max_distance_m",
            f"must be >= min_distance_m ({self.min_distance_m}), got {self.max_distance_m}",
        )


@dataclass
class NavigateConfig:
    """``conf/navigate``: the closed-loop drive to a goal."""

    local_map: LocalMapConfig
    planner: PlannerConfig
    pairs: PairsConfig
    sources: list[str]  # costmap sources, each driven on every pair: SOURCES or a variant's name
    replan_hz: float  # costmap, fusion and plan this often
    keep_plan_margin: float  # the current plan stays while it costs at most (1 + this) x the new one
    goal_tolerance_m: float  # success: the rover's base_link within this of the goal
    speed_mps: float  # pure pursuit's constant commanded speed

    def __post_init__(self) -> None:
        check(self.replan_hz > 0, "navigate.replan_hz", f"must be > 0, got {self.replan_hz}")
        check(self.goal_tolerance_m > 0, "navigate.goal_tolerance_m", f"must be > 0, got {self.goal_tolerance_m}")
        check(self.speed_mps > 0, "navigate.speed_mps", f"must be > 0, got {self.speed_mps}")
        check(self.keep_plan_margin >= 0, "navigate.keep_plan_margin", f"must be >= 0, got {self.keep_plan_margin}")
        check(len(self.sources) > 0, "navigate.sources", "must name at least one source")
        check("constant" in self.sources, "navigate.sources", "must hold constant: the report's reference")
        check(len(set(self.sources)) == len(self.sources), "navigate.sources", f"names a source twice: {self.sources}")
