"""Closed-loop navigation on a costmap (issue #15): the planning layer, numpy only.

local_map  a rolling cost map in odom, fed one BEV costmap at a time (latest | mean)
planner    A* on it: step length x (1 + alpha x cost), a goal off the map projected onto it

Still to come: the drive loop (costmap sources, MuJoCo, pure pursuit) and its stage.
"""

from marstrav.configs.navigate import LocalMapConfig, NavigateConfig, PlannerConfig

from .local_map import LocalCostMap
from .planner import Plan, PlanningError, astar, map_cell_costs, plan_on_map, project_goal

__all__ = [
    "LocalCostMap",
    "LocalMapConfig",
    "NavigateConfig",
    "Plan",
    "PlannerConfig",
    "PlanningError",
    "astar",
    "map_cell_costs",
    "plan_on_map",
    "project_goal",
]
