"""Dataset build speed on smoke bags: frames/s of marstrav.data.build.build_dataset.

    .venv/bin/python benchmarks/dataset.py [--root DIR] [--repeats 2]

Simulates the smoke experiment's rocky terrain into --root (a temporary folder by
default; an existing --root with bags is reused), writes ground-truth poses as the
odometry stage's TUM files, runs the labels stage on them, then times the dataset build
(best of --repeats). Prints the figures and writes reports/benchmarks/dataset.json.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from marstrav.config import compose
from marstrav.io.files import write_json
from marstrav.layout import Layout

ROOT = Path(__file__).resolve().parents[1]
TERRAIN = "rocky"


def overrides(root: Path) -> list[str]:
    data = root / "data"
    group = [] if "dataset" in compose(["experiment=smoke"]) else ["+dataset=default"]
    return [
        "experiment=smoke",
        f"only={TERRAIN}",
        "~terrains.plains",
        "odometry.source=ground_truth",
        *group,
        f"paths.data={data}",
        f"paths.terrain={data}/terrain",
        f"paths.bags={data}/bags",
        f"paths.odometry={data}/odometry",
        f"paths.labels={data}/labels",
        f"paths.dataset={data}/dataset",
        f"paths.reports={root}/reports",
        f"paths.figures={root}/reports/figures",
        f"tracking.uri=sqlite:///{root}/mlflow.db",
        f"tracking.artifact_root={root}/mlartifacts",
    ]


def simulate(cfg) -> None:
    import marstrav.sim  # noqa: F401  (headless GL before mujoco loads)
    from marstrav.sim.stage import run_simulate_stage
    from marstrav.terrain.stage import run_terrain_stage

    run_terrain_stage(cfg)
    run_simulate_stage(cfg)


def ground_truth_inputs(cfg) -> None:
    """The odometry stage's ground-truth TUM files, then the labels stage on them."""
    from hydra.utils import instantiate

    from marstrav.config_types import to_typed
    from marstrav.io.manifest import ok_segments
    from marstrav.labels.stage import run_labels_stage
    from marstrav.odometry import OdometryConfig, ground_truth_trajectory, write_tum

    layout = Layout.from_paths(cfg.paths)
    for segment in ok_segments(layout.manifest(TERRAIN)):
        tum = layout.odometry_poses(TERRAIN, "ground_truth", segment.route_id)
        write_tum(
            tum,
            ground_truth_trajectory(
                layout.bag(TERRAIN, segment.bag),
                instantiate(cfg.topics),
                to_typed(cfg.odometry, OdometryConfig, "odometry"),
            ),
        )
    run_labels_stage(cfg)


def bench_build(cfg, repeats: int) -> dict:
    from marstrav.data.build import build_dataset

    best_s, summary = np.inf, None
    for _ in range(repeats):
        started = time.perf_counter()
        summary = build_dataset(cfg)
        best_s = min(best_s, time.perf_counter() - started)
    frames = summary["frames"]["total"]
    points = frames * summary["points_per_frame"]["mean"]
    return {
        "seconds": round(best_s, 3),
        "frames": frames,
        "frames_per_s": round(frames / best_s, 2),
        "points_per_s": round(points / best_s, 0),
        "ms_per_frame": round(1e3 * best_s / frames, 2),
        "summary": summary,
    }


def bench_bag_open(cfg) -> dict:
    """Seconds to open one bag (rosbags parses metadata and QoS YAML each time): a fixed
    cost per bag, paid 5 times by the build (topic check, tf_static, camera_info, images,
    scans), that dominates on the smoke experiment's few-second bags."""
    from marstrav.io.bags import bag_topics

    bags_dir = Layout.from_paths(cfg.paths).bags_dir(TERRAIN)
    bags = sorted(p for p in bags_dir.iterdir() if (p / "metadata.yaml").is_file())
    started = time.perf_counter()
    for bag in bags:
        bag_topics(bag)
    return {"bags": len(bags), "seconds_per_open": round((time.perf_counter() - started) / len(bags), 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=None, help="work folder (default: a temporary one)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "reports" / "benchmarks" / "dataset.json")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="marstrav-bench-dataset-") as tmp:
        root = args.root or Path(tmp)
        cfg = compose(overrides(root))
        if not Layout.from_paths(cfg.paths).manifest(TERRAIN).is_file():
            simulate(cfg)
        ground_truth_inputs(cfg)
        result = bench_build(cfg, args.repeats)
        opening = bench_bag_open(cfg)
    opens_s = 5 * opening["bags"] * opening["seconds_per_open"]
    without_opens_s = max(result["seconds"] - opens_s, 0.0)
    result["ms_per_frame_without_bag_opens"] = round(1e3 * without_opens_s / result["frames"], 2)

    print(
        f"dataset build: {result['frames_per_s']:.1f} frames/s ({result['frames']} frames in "
        f"{result['seconds']:.2f} s, {result['ms_per_frame']:.1f} ms/frame, {result['points_per_s']:,.0f} points/s)"
    )
    print(
        f"  of which opening bags: {opening['seconds_per_open']:.3f} s per open, 5 per bag, {opening['bags']} bags; "
        f"{result['ms_per_frame_without_bag_opens']:.1f} ms/frame without"
    )
    write_json(
        args.out,
        {
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__},
            "input": {
                "experiment": "smoke",
                "terrain": TERRAIN,
                "poses": "ground_truth",
                "repeats": args.repeats,
                "lidar_stride": int(cfg.dataset.lidar_stride),
                "image_hw": list(cfg.dataset.image_hw or []),
            },
            "build": result,
            "bag_open": opening,
        },
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
