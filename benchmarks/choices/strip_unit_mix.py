"""Is the test strip like the training ground? Terrain-unit shares of the drivable
cells of each region, for the test strip on every side of the map; terrain only, no
labels are read.

    .venv/bin/python benchmarks/choices/strip_unit_mix.py [overrides ...]

Needs the terrain stage's output (`data/terrain/<name>`). Prints one line per terrain
and side and writes reports/benchmarks/strip_unit_mix.json. Units are correlated over
`terrain.texture.patch_scale_m` (and twice that for the relief term), so a strip a few
patches wide holds few independent patches and its mix can differ from the rest of the
map by chance; a table scored on such a strip measures that shift as well as the model.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from marstrav.config import compose
from marstrav.io.files import write_json
from marstrav.layout import Layout
from marstrav.sim.hazards import hazard_map, region_boxes_m, region_ground, unit_cell_counts
from marstrav.sim.routes import as_route_config
from marstrav.terrain.dtm import read_terrain
from marstrav.terrain.product import TERRAIN_UNITS

SIDES = ("east", "west", "north", "south")


def region_shares(product, hazards, regions) -> dict:
    """Unit share of the free cells of the training ground and of the test strip."""
    boxes = region_boxes_m(product, regions)
    out = {}
    for kind in ("training", "test"):
        counts = unit_cell_counts(product.classes, region_ground(hazards, boxes[kind])).astype(float)
        out[kind] = dict(zip(TERRAIN_UNITS, np.round(counts / max(counts.sum(), 1.0), 4).tolist()))
    return out


def main() -> None:
    cfg = compose(overrides=sys.argv[1:])
    routes = as_route_config(cfg.routes)
    result = {}
    for terrain in cfg.terrains:
        product = read_terrain(Layout.from_paths(cfg.paths).terrain_dir(terrain))
        hazards = hazard_map(product, routes.hazards)
        result[terrain] = {}
        for side in SIDES:
            shares = region_shares(product, hazards, dataclasses.replace(routes.regions, test_side=side))
            result[terrain][side] = shares
            l1 = sum(abs(shares["test"][u] - shares["training"][u]) for u in TERRAIN_UNITS)
            mark = "  <- configured" if side == routes.regions.test_side else ""
            print(
                f"{terrain:>8} {side:>5}: training "
                + " ".join(f"{u} {shares['training'][u]:.2f}" for u in TERRAIN_UNITS)
                + " | test "
                + " ".join(f"{u} {shares['test'][u]:.2f}" for u in TERRAIN_UNITS)
                + f" | L1 {l1:.2f}{mark}"
            )
    write_json("reports/benchmarks/strip_unit_mix.json", result)


if __name__ == "__main__":
    main()
