"""`marstrav predict`: a trained costmap network over a user's ROS 2 bag.

frames       the dataset stage's network input frames of a bag (its own frame loop)
network      the network from a checkpoint and the composed config; one frame through it
costmap_bag  OccupancyGrid encoding (axis order, scale), the costmap bag writer
figure       OUT/costmaps.png: camera, BEV points and costmap of a few frames
run          predict_bag: frames -> network -> costmap bag
"""

from .costmap_bag import CostmapBagWriter, occupancy_data, occupancy_grid_msg
from .network import checkpoint_path, checkpoint_variant, load_costmap_network, predict_costmap
from .run import BAG_NAME, PredictOptions, Prediction, check_bag_topics, predict_bag

__all__ = [
    "BAG_NAME",
    "CostmapBagWriter",
    "PredictOptions",
    "Prediction",
    "check_bag_topics",
    "checkpoint_path",
    "checkpoint_variant",
    "load_costmap_network",
    "occupancy_data",
    "occupancy_grid_msg",
    "predict_bag",
    "predict_costmap",
]
