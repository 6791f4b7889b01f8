"""A* and fusion speed on the default local map (conf/navigate: 30 m at 0.2 m, 150 x 150 cells).

    .venv/bin/python benchmarks/navigate_planner.py [--repeats 5]

Times `plan_on_map` from the rover (the map's centre) to a goal 25 m away, projected
onto the map's edge, on four maps: free ground (the heuristic is exact, A* walks
straight), seeded uniform random costs, cost 1 everywhere but one far cell (the
heuristic, scaled by the cheapest cell, is 1 + alpha times too low: A* searches like
Dijkstra, the worst case), and a map never observed (unknown_cost everywhere); and `LocalCostMap.fuse` of one default BEV costmap
(conf/bev) at an oblique heading. Prints the figures and writes
reports/benchmarks/navigate_planner.json. Each timing is the best of --repeats runs.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from marstrav.io.files import write_json
from marstrav.navigate import LocalCostMap, plan_on_map
from marstrav.testing.config import typed_config

ROOT = Path(__file__).resolve().parents[1]
START_XY_M = (0.1, 0.1)
GOAL_XY_M = (0.1 + 25.0 * math.cos(0.3), 0.1 + 25.0 * math.sin(0.3))  # off the map: projected to its edge


def best_time(fn, repeats: int):
    best, result = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def maps(cfg) -> dict[str, LocalCostMap]:
    def observed(cost: np.ndarray) -> LocalCostMap:
        m = LocalCostMap(cfg.local_map, START_XY_M)
        m.cost[:], m.count[:] = cost, 1
        return m

    n = cfg.local_map.num_cells
    costly = np.ones((n, n))
    costly[0, 0] = 0.0  # one free cell: the heuristic counts every step at its length, 1 + alpha times too low
    return {
        "free": observed(np.zeros((n, n))),
        "random": observed(np.random.default_rng(0).uniform(0.0, 1.0, (n, n))),
        "costly": observed(costly),
        "unknown": LocalCostMap(cfg.local_map, START_XY_M),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks" / "navigate_planner.json")
    args = parser.parse_args()

    cfg = typed_config("navigate")
    n = cfg.local_map.num_cells
    results = {}
    for name, local_map in maps(cfg).items():
        seconds, plan = best_time(lambda m=local_map: plan_on_map(m, START_XY_M, GOAL_XY_M, cfg.planner), args.repeats)
        results[name] = {"plan_ms": 1000 * seconds, "path_cells": len(plan.cells), "length_m": plan.length_m}
        print(f"A* {n} x {n}, {name}: {1000 * seconds:.0f} ms ({len(plan.cells)} cells, {plan.length_m:.1f} m)")

    grid = typed_config("bev")
    costmap = np.random.default_rng(1).uniform(0.0, 1.0, grid.shape)
    observed = np.ones(grid.shape, dtype=bool)

    def fuse_once():
        m = LocalCostMap(cfg.local_map, START_XY_M)
        return m.fuse(costmap, observed, grid, (START_XY_M[0], START_XY_M[1], 0.3))

    fuse_s, cells = best_time(fuse_once, args.repeats)
    print(f"fuse one {grid.shape[0]} x {grid.shape[1]} BEV costmap at 0.3 rad: {1000 * fuse_s:.1f} ms ({cells} cells)")

    write_json(
        args.out,
        {
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__},
            "map_cells": [n, n],
            "cell_size_m": cfg.local_map.cell_size_m,
            "alpha": cfg.planner.alpha,
            "unknown_cost": cfg.planner.unknown_cost,
            "goal_distance_m": 25.0,
            "repeats": args.repeats,
            "plan": results,
            "fuse": {"bev_cells": list(grid.shape), "fuse_ms": 1000 * fuse_s, "map_cells_written": cells},
        },
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
