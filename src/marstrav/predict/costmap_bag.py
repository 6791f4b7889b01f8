"""The costmap bag: `nav_msgs/OccupancyGrid` costmaps, `/tf`, and copies of input messages.

Encoding of one costmap (`occupancy_data`). The network's costmap is a BEV array
``a[i, j]`` (`marstrav.bev_grid`): axis 0 ``i`` along base_link x (forward), axis 1
``j`` along y (left); cell (i, j) covers x in [x_min_m + i c, x_min_m + (i + 1) c) and
y in [y_min_m + j c, y_min_m + (j + 1) c), c = cell_size_m. An OccupancyGrid
(nav_msgs/MapMetaData) has ``width`` cells along its frame's x and ``height`` along y,
its cell (0, 0) has its corner at ``origin``, and ``data`` is row-major with x
fastest: ``data[row * width + col]`` is the cell at x = origin.x + (col + 0.5) c,
y = origin.y + (row + 0.5) c. So, with the grid in base_link, origin
(x_min_m, y_min_m, 0) and identity rotation:

    width = nx (cells along x), height = ny (cells along y), col = i, row = j,
    data[j * nx + i] = cost(a[i, j]),  i.e. data = a.T.ravel() (C order)

and cost(p) = round(100 p) for a finite predicted TC p in [0, 1] (0 free ... 100 most
costly, the OccupancyGrid scale), -1 (unknown) where p is not finite or the cell is
masked (``--only-observed``: cells holding no input point).
"""

from __future__ import annotations

import numpy as np

from marstrav.bev_grid import BevGrid
from marstrav.io.bag_reader import _open  # the io package's opener: folder or .mcap, one-line BagErrors
from marstrav.io.bags import BagWriter
from marstrav.io.messages import TF_MESSAGE, TYPES, BagError, header_msg, tf_message, time_msg

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
TF_TOPIC = "/tf"
UNKNOWN_COST = -1


def occupancy_data(costmap: np.ndarray, unknown: np.ndarray | None = None) -> np.ndarray:
    """(nx * ny,) int8 OccupancyGrid data of a (nx, ny) predicted TC map (module doc).

    round(100 p) (half to even, as numpy's rint) clipped to [0, 100]; -1 where p is not
    finite or `unknown` (nx, ny) is True.
    """
    costmap = np.asarray(costmap, dtype=np.float64)
    cost = np.rint(100.0 * np.clip(costmap, 0.0, 1.0))
    missing = ~np.isfinite(costmap)
    if unknown is not None:
        missing |= np.asarray(unknown, dtype=bool)
    cost = np.where(missing, UNKNOWN_COST, cost)
    return np.ascontiguousarray(cost.T, dtype=np.int8).reshape(-1)


def occupancy_grid_msg(stamp_ns: int, frame_id: str, grid: BevGrid, data: np.ndarray):
    """An OccupancyGrid over the BEV grid in `frame_id` (module doc for the layout)."""
    g = "geometry_msgs/msg/"
    data = np.asarray(data, dtype=np.int8).reshape(-1)
    if len(data) != grid.num_cells_x * grid.num_cells_y:
        raise ValueError(f"costmap has {len(data)} cells, the grid {grid.num_cells_x} x {grid.num_cells_y}")
    origin = TYPES[g + "Pose"](
        position=TYPES[g + "Point"](x=float(grid.x_min_m), y=float(grid.y_min_m), z=0.0),
        orientation=TYPES[g + "Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    info = TYPES["nav_msgs/msg/MapMetaData"](
        map_load_time=time_msg(stamp_ns),
        resolution=float(grid.cell_size_m),
        width=grid.num_cells_x,
        height=grid.num_cells_y,
        origin=origin,
    )
    return TYPES[OCCUPANCY_GRID](header=header_msg(stamp_ns, frame_id), info=info, data=data.copy())


class CostmapBagWriter(BagWriter):
    """BagWriter plus what a costmap bag needs: OccupancyGrid, /tf, raw message copies."""

    def write_costmap(self, topic: str, stamp_ns: int, frame_id: str, grid: BevGrid, data: np.ndarray) -> None:
        self._put(topic, OCCUPANCY_GRID, stamp_ns, occupancy_grid_msg(stamp_ns, frame_id, grid, data))

    def write_tf(self, stamp_ns: int, parent: str, child: str, translation, quaternion_xyzw) -> None:
        """One T_parent_child on /tf (tf2_msgs/TFMessage), stamped and logged at stamp_ns."""
        msg = tf_message(stamp_ns, [(parent, child, translation, quaternion_xyzw)])
        self._put(TF_TOPIC, TF_MESSAGE, stamp_ns, msg)

    def write_raw(self, topic: str, msgtype: str, log_ns: int, raw: bytes) -> None:
        """A message as the input bag stored it (serialised CDR), logged at log_ns."""
        row = np.frombuffer(bytes(raw), dtype=np.uint8)[None, :]
        self._put_serialised(topic, msgtype, np.array([log_ns], dtype=np.int64), row)


def raw_messages(bag, topic: str):
    """(index, log time ns, msgtype, serialised bytes) of every message on topic, in log-time
    order: the order `marstrav.io.bags` readers decode them in, so index k is their k-th."""
    with _open(bag) as (path, reader):
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:
            raise BagError(path, f"no topic {topic}")
        for index, (connection, log_ns, raw) in enumerate(reader.messages(connections=connections)):
            yield index, int(log_ns), connection.msgtype, raw
