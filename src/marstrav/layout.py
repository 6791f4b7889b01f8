"""Where every stage's outputs live: each file name written once, under the roots of conf/paths.

``Layout.from_paths(cfg.paths)`` gives the paths the stages write and read, e.g. with
conf/paths/default.yaml::

    layout.manifest("rocky")                   data/bags/rocky/manifest.json
    layout.odometry_poses("rocky", "kiss_icp", "rocky-seg0001")
                                               data/odometry/rocky/kiss_icp/rocky-seg0001.tum
    layout.tc_map("rocky", "rocky-seg0001")    data/labels/rocky/rocky-seg0001/tc_map.npz
    layout.tc_normalizer                       data/labels/tc_normalizer.json
    layout.metrics("labels")                   reports/metrics/labels.json
    layout.figure("odometry")                  reports/figures/odometry.png

Paths are as configured (relative ones to the working directory: the repository under
``dvc repro``). A stage that writes into a staging folder first takes
``dataclasses.replace(layout, odometry=staging)``: the same names under the other root.
What is inside a terrain folder or a bag is the business of `marstrav.terrain.dtm`
and `marstrav.io.bags`; this module stops at their folders.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path


@dataclass(frozen=True)
class Layout:
    """The roots of conf/paths, and every output path under them."""

    data: Path
    terrain: Path
    bags: Path
    odometry: Path
    labels: Path
    dataset: Path
    reports: Path
    figures: Path
    benchmarks: Path
    cache: Path
    encoders: Path

    @classmethod
    def from_paths(cls, paths: Mapping) -> Layout:
        """The layout of the `paths` config group (each root a path string)."""
        return cls(**{f.name: Path(str(paths[f.name])) for f in fields(cls)})

    # ---- reports/ (every stage) ------------------------------------------------------

    @property
    def metrics_dir(self) -> Path:
        """reports/metrics/: each stage's small metrics file (durations, summaries)."""
        return self.reports / "metrics"

    def metrics(self, name: str) -> Path:
        """reports/metrics/<name>.json, e.g. metrics("simulate_rocky")."""
        return self.metrics_dir / f"{name}.json"

    def report(self, name: str) -> Path:
        """reports/<name>.json: a stage's per-bag or per-study report, e.g. report("odometry")."""
        return self.reports / f"{name}.json"

    def figure(self, name: str) -> Path:
        """reports/figures/<name>.png, e.g. figure("terrain_rocky")."""
        return self.figures / f"{name}.png"

    def ablation_table(self, suffix: str) -> Path:
        """reports/ablation.<suffix> (md or csv): the paper's table."""
        return self.reports / f"ablation.{suffix}"

    def benchmark(self, name: str) -> Path:
        """reports/benchmarks/<name>: a benchmark script's result file (name with suffix)."""
        return self.benchmarks / name

    # ---- terrain ---------------------------------------------------------------------

    def terrain_dir(self, terrain: str) -> Path:
        """data/terrain/<terrain>/: one terrain product (marstrav.terrain.dtm)."""
        return self.terrain / terrain

    def terrain_meta(self, terrain: str) -> Path:
        """data/terrain/<terrain>/meta.json: source, resolution, extent, statistics."""
        return self.terrain_dir(terrain) / "meta.json"

    # ---- simulate --------------------------------------------------------------------

    def bags_dir(self, terrain: str) -> Path:
        """data/bags/<terrain>/: the terrain's bags, route plan, results and manifest."""
        return self.bags / terrain

    def bag(self, terrain: str, bag: str) -> Path:
        """data/bags/<terrain>/<bag>/: one ROS 2 bag (folder name as the manifest gives it)."""
        return self.bags_dir(terrain) / bag

    def routes_plan(self, terrain: str) -> Path:
        """data/bags/<terrain>/routes.json: the route plan."""
        return self.bags_dir(terrain) / "routes.json"

    def segment_result(self, terrain: str, route_id: str) -> Path:
        """data/bags/<terrain>/results/<route_id>.json: one segment's outcome."""
        return self.bags_dir(terrain) / "results" / f"{route_id}.json"

    def manifest(self, terrain: str) -> Path:
        """data/bags/<terrain>/manifest.json: every segment (marstrav.io.manifest)."""
        return self.bags_dir(terrain) / "manifest.json"

    # ---- odometry --------------------------------------------------------------------

    def odometry_poses(self, terrain: str, source: str, route_id: str) -> Path:
        """data/odometry/<terrain>/<source>/<route_id>.tum (source kiss_icp or ground_truth)."""
        return self.odometry / terrain / source / f"{route_id}.tum"

    def kiss_icp_bag(self, terrain: str, route_id: str) -> Path:
        """data/odometry/<terrain>/kiss_icp/<route_id>/: the KISS-ICP poses as a ROS 2 bag."""
        return self.odometry / terrain / "kiss_icp" / route_id

    # ---- labels ----------------------------------------------------------------------

    @property
    def tc_normalizer(self) -> Path:
        """data/labels/tc_normalizer.json: fitted on the training routes' cells."""
        return self.labels / "tc_normalizer.json"

    def labels_dir(self, terrain: str, route_id: str) -> Path:
        """data/labels/<terrain>/<route_id>/: one bag's labels."""
        return self.labels / terrain / route_id

    def label_cells(self, terrain: str, route_id: str) -> Path:
        """data/labels/<terrain>/<route_id>/cells.csv: TC per 0.2 m cell."""
        return self.labels_dir(terrain, route_id) / "cells.csv"

    def tc_map(self, terrain: str, route_id: str) -> Path:
        """data/labels/<terrain>/<route_id>/tc_map.npz: the BGK map of the bag's TC."""
        return self.labels_dir(terrain, route_id) / "tc_map.npz"

    # ---- encoder, train, evaluate ----------------------------------------------------

    @property
    def encoder_description(self) -> Path:
        """data/encoders/encoder.json: the image encoder the training runs load."""
        return self.encoders / "encoder.json"

    @property
    def models(self) -> Path:
        """data/models/: one folder per trained variant."""
        return self.data / "models"

    def model_dir(self, variant: str) -> Path:
        """data/models/<variant>/: curves.csv, curves.json, checkpoints/."""
        return self.models / variant

    def checkpoints_dir(self, variant: str) -> Path:
        """data/models/<variant>/checkpoints/: best.ckpt, last.ckpt, run.json."""
        return self.model_dir(variant) / "checkpoints"

    def best_checkpoint(self, variant: str) -> Path:
        """data/models/<variant>/checkpoints/best.ckpt: what evaluation loads."""
        return self.checkpoints_dir(variant) / "best.ckpt"

    def last_checkpoint(self, variant: str) -> Path:
        """data/models/<variant>/checkpoints/last.ckpt: where an interrupted run resumes."""
        return self.checkpoints_dir(variant) / "last.ckpt"

    def run_state(self, variant: str) -> Path:
        """data/models/<variant>/checkpoints/run.json: fingerprint, MLflow run id, duration."""
        return self.checkpoints_dir(variant) / "run.json"

    def curves(self, variant: str, suffix: str = "json") -> Path:
        """data/models/<variant>/curves.<suffix> (json or csv): one row per validation check."""
        return self.model_dir(variant) / f"curves.{suffix}"

    def curves_plot(self, variant: str) -> Path:
        """reports/metrics/curves_<variant>.csv: the copy of curves.csv that `dvc plots` draws."""
        return self.metrics_dir / f"curves_{variant}.csv"

    @property
    def eval_predictions(self) -> Path:
        """data/eval/predictions/: each evaluated row's test-frame predictions (<row>.npy)."""
        return self.data / "eval" / "predictions"
