"""The terrain stage: build each selected terrain, write it, measure it, draw it."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from hydra.utils import instantiate
from omegaconf import DictConfig

from marstrav.errors import InputError
from marstrav.io.files import write_json
from marstrav.layout import Layout
from marstrav.selection import selected_terrain_names
from marstrav.terrain.dtm import read_terrain, write_terrain
from marstrav.terrain.figure import save_terrain_figure
from marstrav.terrain.stats import terrain_statistics

log = logging.getLogger(__name__)


def selected_terrains(cfg: DictConfig) -> dict[str, DictConfig]:
    """The single `terrain` chosen on the command line, or `terrains` (all, or `only`)."""
    if cfg.get("terrain") is not None:
        return {cfg.terrain.name: cfg.terrain}
    return {name: cfg.terrains[name] for name in selected_terrain_names(cfg)}


def measure(folder: Path, spec: DictConfig) -> dict:
    """Statistics of the terrain as written (re-read from disk, not from memory)."""
    product = read_terrain(folder)
    rocks = spec.get("rocks")
    return terrain_statistics(
        product.elevation_m,
        product.resolution_m,
        product.rocks,
        abundance_k=rocks.abundance_k if rocks else None,
        rock_diameter_min_m=rocks.diameter_min_m if rocks else 0.1,
        rock_bake_max_m=rocks.body_diameter_min_m if rocks else 1.0,
    )


def build_terrain(name: str, spec: DictConfig, layout: Layout) -> dict:
    """Build one terrain into its folder of `layout`; returns its statistics."""
    product = instantiate(spec, name=name).build()
    folder = write_terrain(product, layout.terrain_dir(name))
    stats = measure(folder, spec)
    write_terrain(product, folder, statistics=stats)  # meta.json carries them too
    save_terrain_figure(product, layout.figure(f"terrain_{name}"), stats)
    log.info(
        "terrain %s: %s cells, RMS slope %.2f deg, %d rock bodies",
        name,
        "x".join(map(str, product.shape)),
        stats["rms_slope_deg"],
        stats["rock_bodies"],
    )
    return {
        "source": product.meta["source"],
        "shape": list(product.shape),
        "resolution_m": product.resolution_m,
        "craters_placed": product.meta.get("craters_placed"),
        **stats,
    }


def run_terrain_stage(cfg: DictConfig) -> dict[str, dict]:
    """Build the selected terrains; each gets `reports/metrics/terrain_<name>.json`
    (its statistics and how long it took)."""
    results, layout = {}, Layout.from_paths(cfg.paths)
    for name, spec in selected_terrains(cfg).items():
        started = time.perf_counter()
        stats = build_terrain(name, spec, layout)
        stats["duration_s"] = round(time.perf_counter() - started, 2)
        write_json(layout.metrics(f"terrain_{name}"), stats)
        results[name] = stats
    return results


def write_terrain_report(cfg: DictConfig) -> Path:
    """`reports/terrain.json`: the measured statistics of every configured terrain,
    read back from each terrain's meta.json (so it is deterministic)."""
    terrains, layout = {}, Layout.from_paths(cfg.paths)
    for name in cfg.terrains:
        meta_path = layout.terrain_meta(name)
        if not meta_path.is_file():
            raise InputError(meta_path, "missing: run the terrain stage for this terrain first")
        meta = json.loads(meta_path.read_text())
        terrains[name] = {
            "source": meta["source"],
            "resolution_m": meta["resolution_m"],
            "extent_m": meta["extent_m"],
            "craters_placed": meta.get("craters_placed"),
            **meta["statistics"],
        }
    return write_json(layout.report("terrain"), {"terrains": terrains})
