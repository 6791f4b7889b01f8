"""The drive bag: the rover's sensors as the simulate stage records them, plus what it planned.

Besides the simulate stage's topics (`marstrav.sim.recorder`: LiDAR, camera, IMU,
ground truth on /odom and /tf), every replanning tick adds, in the ``odom`` frame (the
rover's start pose, the frame its odometry and local map live in):

- ``/navigate/costmap`` (nav_msgs/OccupancyGrid): the fused local cost map
  (`marstrav.predict.costmap_bag.occupancy_data`: 0-100, -1 unknown);
- ``/navigate/plan`` (nav_msgs/Path): the A* plan to the goal;
- ``/navigate/odometry`` (nav_msgs/Odometry): the online odometry's base pose.

A viewer places the odom frame with a static map -> odom transform at the start pose
(`write_tf_static` below), so the plan and costmap lie over the ground truth.
"""

from __future__ import annotations

import numpy as np

from marstrav.bev_grid import BevGrid
from marstrav.io.bags import BagWriter
from marstrav.io.messages import TYPES, header_msg
from marstrav.navigate.local_map import LocalCostMap
from marstrav.predict.costmap_bag import OCCUPANCY_GRID, occupancy_data, occupancy_grid_msg

COSTMAP_TOPIC = "/navigate/costmap"
PLAN_TOPIC = "/navigate/plan"
ODOMETRY_TOPIC = "/navigate/odometry"
PATH = "nav_msgs/msg/Path"


def local_map_grid(local_map: LocalCostMap) -> BevGrid:
    """The local map's cells as a grid in odom (axis 0 along odom x, as a BEV grid's along base x)."""
    c, n = local_map.cell_size_m, local_map.num_cells
    x0, y0 = local_map.origin_cell[0] * c, local_map.origin_cell[1] * c
    return BevGrid(x0, x0 + n * c, y0, y0 + n * c, -1.0, 1.0, c)


def path_msg(stamp_ns: int, frame_id: str, points_xy_m: np.ndarray):
    """nav_msgs/Path of (n, 2) points, each pose facing along the path (the last as the one before)."""
    g = "geometry_msgs/msg/"
    points = np.asarray(points_xy_m, dtype=np.float64).reshape(-1, 2)
    step = np.diff(points, axis=0)
    yaw = np.arctan2(step[:, 1], step[:, 0]) if len(step) else np.zeros(0)
    yaw = np.r_[yaw, yaw[-1:] if len(yaw) else [0.0]]
    poses = [
        TYPES[g + "PoseStamped"](
            header=header_msg(stamp_ns, frame_id),
            pose=TYPES[g + "Pose"](
                position=TYPES[g + "Point"](x=float(x), y=float(y), z=0.0),
                orientation=TYPES[g + "Quaternion"](x=0.0, y=0.0, z=float(np.sin(a / 2)), w=float(np.cos(a / 2))),
            ),
        )
        for (x, y), a in zip(points, yaw)
    ]
    return TYPES[PATH](header=header_msg(stamp_ns, frame_id), poses=poses)


class NavigationBagWriter(BagWriter):
    """BagWriter plus the local cost map and the plan."""

    def write_local_map(self, stamp_ns: int, frame_id: str, local_map: LocalCostMap) -> None:
        data = occupancy_data(local_map.cost)
        msg = occupancy_grid_msg(stamp_ns, frame_id, local_map_grid(local_map), data)
        self._put(COSTMAP_TOPIC, OCCUPANCY_GRID, stamp_ns, msg)

    def write_plan(self, stamp_ns: int, frame_id: str, points_xy_m: np.ndarray) -> None:
        self._put(PLAN_TOPIC, PATH, stamp_ns, path_msg(stamp_ns, frame_id, points_xy_m))
