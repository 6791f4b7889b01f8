"""A segment's bag depends only on (config, seed, route): not on which segments the
same process drove before, nor on n_jobs, sharding or an interrupted-then-resumed run."""

import dataclasses
import shutil
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from marstrav.config import compose
from marstrav.io.bags import Topics
from marstrav.sim.collect import drive_route
from marstrav.sim.routes import Route
from marstrav.sim.rover import build_rover_world
from marstrav.sim.stage import collect_terrain
from marstrav.terrain.stage import run_terrain_stage
from marstrav.testing.config import typed_config
from marstrav.testing.terrain import terrain_from_elevation


def _route(route_id: str, start_xy, yaw_rad: float, length_m: float = 1.2) -> Route:
    along = np.linspace(0.0, length_m, 7)
    waypoints = np.asarray(start_xy) + along[:, None] * [np.cos(yaw_rad), np.sin(yaw_rad)]
    return Route(route_id, route_id, "train", waypoints, yaw_rad, 0.9, length_m, {})


def _camera_frames(bag_dir: Path) -> list[bytes]:
    (mcap_file,) = bag_dir.glob("*.mcap")
    with open(mcap_file, "rb") as handle:
        return [
            message.data
            for _schema, channel, message in make_reader(handle).iter_messages()
            if channel.topic == Topics().camera
        ]


def test_camera_frames_do_not_depend_on_the_segment_driven_before(tmp_path):
    # 12 m map, 10 m fine ground patch. Route a starts mid-map: its camera looks 4 m
    # ahead and moves the patch east. Route b starts at the west edge: the patch there is
    # clamped, so b's look point stays within recentre_m of it and nothing forces a move.
    y, x = np.mgrid[0:240, 0:240] * 0.05
    terrain = terrain_from_elevation("bumps", 0.12 * np.sin(x / 0.7) * np.cos(y / 0.6), 0.05)
    sensors = dataclasses.replace(typed_config("sensors"), lidar=typed_config("sensors.lidar", points_per_s=20_000.0))
    world, rover = build_rover_world(terrain, typed_config("sim"), typed_config("rover"), sensors)
    a, b = _route("a", (0.0, 0.0), 0.0), _route("b", (-4.0, 0.0), 0.0)
    frames = []
    for i, route in enumerate((b, a, b)):  # b first in this world (as in a new process), then after a
        result = drive_route(world, rover, sensors, route, Topics(), typed_config("collect"), 0, tmp_path / f"{i}")
        assert result.status == "ok", result.reason
        frames.append(_camera_frames(tmp_path / f"{i}"))
    first, after_a = frames[0], frames[2]
    assert len(first) >= 5 and first != frames[1]
    assert len(after_a) == len(first)
    assert [i for i, (f, g) in enumerate(zip(first, after_a)) if f != g] == []  # frames that differ


def _smoke(root: Path, *overrides: str):
    """The smoke experiment's terrain rocky, with every output under ``root``."""
    return compose(
        [
            "experiment=smoke",
            "only=rocky",
            f"paths.terrain={root}/terrain",
            f"paths.bags={root}/bags",
            f"paths.reports={root}/reports",
            f"paths.figures={root}/figures",
            *overrides,
        ]
    )


def _files(bags: Path) -> dict[str, bytes]:
    """Every bag file (MCAP, metadata.yaml) and segment result of a terrain, by path."""
    return {str(p.relative_to(bags)): p.read_bytes() for p in sorted(bags.glob("*/*")) if p.is_file()}


def test_smoke_bags_are_the_same_for_n_jobs_and_a_resumed_run(tmp_path):
    """Four segments of the smoke terrain (every 5th route), driven three ways."""
    run_terrain_stage(_smoke(tmp_path / "one"))
    for name in ("two", "resumed"):
        shutil.copytree(tmp_path / "one" / "terrain", tmp_path / name / "terrain")
    subset = ["collect.shard.count=5", "collect.shard.index=1"]  # routes 1, 6, 11, 16 of 20
    collect_terrain(_smoke(tmp_path / "one", "collect.n_jobs=1", *subset), "rocky")
    collect_terrain(_smoke(tmp_path / "two", "collect.n_jobs=2", *subset), "rocky")
    # Interrupted after routes 6 and 16, then resumed: 1 and 11 are driven by this
    # process, whose world has just driven other segments.
    collect_terrain(
        _smoke(tmp_path / "resumed", "collect.n_jobs=1", "collect.shard.count=10", "collect.shard.index=6"), "rocky"
    )
    collect_terrain(_smoke(tmp_path / "resumed", "collect.n_jobs=1", *subset), "rocky")

    one = _files(tmp_path / "one" / "bags" / "rocky")
    assert sum(name.endswith(".mcap") for name in one) >= 3  # segments that finished ok
    for run in ("two", "resumed"):
        other = _files(tmp_path / run / "bags" / "rocky")
        assert other.keys() == one.keys(), run
        assert [name for name in one if one[name] != other[name]] == [], run
