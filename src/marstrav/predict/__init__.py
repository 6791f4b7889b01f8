"""`marstrav predict`: a trained costmap network over a user's ROS 2 bag.

frames       the dataset stage's network input frames of a bag (its own frame loop)
network      the network from a checkpoint (or an MLflow model) and the config; one frame through it
costmap_bag  OccupancyGrid encoding (axis order, scale), the costmap bag writer
figure       OUT/costmaps.png: camera, BEV points and costmap of a few frames
run          predict_bag: frames -> network -> costmap bag
"""

from .costmap_bag import CostmapBagWriter, occupancy_data, occupancy_grid_msg
from .network import (
    ModelSource,
    checkpoint_path,
    checkpoint_variant,
    is_mlflow_uri,
    load_costmap_network,
    mlflow_model,
    predict_costmap,
)
from .run import BAG_NAME, Prediction, PredictOptions, check_bag_topics, predict_bag

__all__ = [
    "BAG_NAME",
    "CostmapBagWriter",
    "ModelSource",
    "PredictOptions",
    "Prediction",
    "check_bag_topics",
    "checkpoint_path",
    "checkpoint_variant",
    "is_mlflow_uri",
    "load_costmap_network",
    "mlflow_model",
    "occupancy_data",
    "occupancy_grid_msg",
    "predict_bag",
    "predict_costmap",
]
